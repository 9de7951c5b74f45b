"""Worker processes for parallel simulation: one place for how they are started and stopped."""

import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor


def _exit_with_parent(parent: int, poll_s: float = 0.5) -> None:
    """Worker initialiser: exit when the parent process is gone (killed with SIGTERM or SIGKILL,
    it cannot shut its pool down, and its workers would linger as orphans, holding a core)."""

    def watch():
        while os.getppid() == parent:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="exit-with-parent").start()


def process_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes that exit with this one.

    "spawn", not "fork": forking a process that already runs Drake's and VTK's threads can deadlock.
    """
    import multiprocessing

    return ProcessPoolExecutor(
        workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_exit_with_parent,
        initargs=(os.getpid(),),
    )
