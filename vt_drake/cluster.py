"""The execution layer: independent units of work (an episode, a seeded evaluation) as Ray tasks.

``connect(address, workers)`` joins a running Ray cluster (``auto`` or
``HOST:PORT``) or, with no address, starts a local Ray instance on this
machine (every CPU); it returns the CPUs the caller's work may use (at most
``workers``: what the caller keeps in flight). ``run(fn, items)`` submits ``fn(item)``
for each item as a task (of one CPU unless asked), keeps about two per CPU in flight, and
yields ``(item, result)`` as tasks finish. A task whose worker process dies
(killed, out of memory, a lost node) is retried by Ray (``RETRIES``); an
exception raised by ``fn`` itself is not retried and propagates to the
caller. Worker processes live as long as the Ray instance: a task that runs
episodes reuses its process's loops (``closed_loop.shared_loop``), so a worker's
memory stays flat over any number of episodes (``benchmarks/bench_cluster.py``'s
soak). Results travel back to the driver, which alone writes files: no
shared file system is assumed.

Ray replaced the project's own process pool: one mechanism for this machine
and a cluster. Ray sets ``OMP_NUM_THREADS`` to a task's CPUs, so torch in a
one-CPU task runs one thread, as the env workers do.
"""

import os
import signal
import threading

RETRIES = 3  # of a task whose worker process died


def connect(address: str | None = None, workers: int | None = None) -> int:
    """Connects (once per process) and returns the number of CPUs the work may use."""
    import ray

    if not ray.is_initialized():
        options = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
        # Ray's core worker takes SIGTERM (and SIGHUP) over with a handler that prints a C++ stack and exits: the
        # command's own handler (a clean stop, logs closed, Ray shut down at exit) is put back after it.
        main = threading.current_thread() is threading.main_thread()
        handlers = {n: signal.getsignal(n) for n in (signal.SIGTERM, signal.SIGHUP)} if main else {}
        if address:
            ray.init(address=address, **options)
        else:
            # Ray runs workers at niceness 15 by default: beside any other busy process (a training run)
            # they starve, an episode taking 20x its time. Ours are the work, at normal priority.
            os.environ.setdefault("RAY_worker_niceness", "0")
            # Every core: ``workers`` bounds this call's tasks (below), not the process's later work (a first
            # call with one worker would leave a later two-actor vector env waiting for a CPU forever).
            ray.init(num_cpus=os.cpu_count() or 1, **options)
        for signum, handler in handlers.items():
            if callable(handler):
                signal.signal(signum, handler)
    cpus = int(ray.cluster_resources().get("CPU", 1))
    return min(cpus, workers) if workers else cpus


def run(fn, items, in_flight: int, cpus: int = 1):
    """Yields (item, fn(item)) in completion order, ``in_flight`` tasks of ``cpus`` CPUs at a time at most."""
    import ray

    remote = ray.remote(num_cpus=cpus, max_retries=RETRIES)(fn)
    items, pending, end = iter(items), {}, object()
    while True:
        while len(pending) < in_flight:
            item = next(items, end)
            if item is end:
                break
            pending[remote.remote(item)] = item
        if not pending:
            return
        (ready,), _ = ray.wait(list(pending), num_returns=1)
        item = pending.pop(ready)
        yield item, ray.get(ready)
