"""The execution layer: results in completion order for every item."""

import os

from vt_drake.cluster import connect, run


def test_every_item_once_and_workers_are_reused():
    def _pid_of(item):  # defined here: Ray ships it by value (this test module is not importable by workers)
        return item, os.getpid()

    cpus = connect(workers=2)
    items = list(range(10 * cpus + 1))
    results = dict(run(_pid_of, items, in_flight=cpus))
    assert sorted(results) == items and all(results[i][0] == i for i in items)
    pids = [pid for _, pid in results.values()]
    assert len(set(pids)) <= cpus  # workers are reused, never replaced


def test_a_checkpoint_travels_with_the_tasks(tmp_path):
    """Evaluation tasks get a policy file's bytes through Ray, not the driver's file system."""
    from vt_drake.rl.evaluation import _local, _shipped

    def _read(item):
        path = _local(item)
        return path, open(path, "rb").read()

    connect(workers=2)
    assert _shipped("heuristic") == "heuristic"  # names travel as they are
    path = tmp_path / "policy.pt"
    path.write_bytes(b"weights")
    shipped = _shipped(path)
    path.unlink()  # the workers never read the driver's file
    ((_, (local, data)),) = run(_read, [shipped], in_flight=1)
    assert data == b"weights" and local != str(path)


def test_a_first_call_with_one_worker_leaves_every_cpu_to_later_work():
    """connect(workers=1) bounds that caller's tasks, not the Ray instance: a later vector env of two
    actors (a test after the locator's renders) found one CPU and waited forever."""
    import ray

    ray.shutdown()
    assert connect(workers=1) == 1
    assert ray.cluster_resources()["CPU"] == (os.cpu_count() or 1)
