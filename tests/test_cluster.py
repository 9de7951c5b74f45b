"""The execution layer: results in completion order for every item, and worker processes replaced."""

import os

from vt_drake.cluster import MAX_CALLS, connect, run


def test_every_item_once_and_workers_are_replaced_after_max_calls():
    def _pid_of(item):  # defined here: Ray ships it by value (this test module is not importable by workers)
        return item, os.getpid()

    cpus = connect(workers=2)
    items = list(range(2 * cpus * MAX_CALLS + 1))  # more tasks than the workers may run before replacement
    results = dict(run(_pid_of, items, in_flight=cpus))
    assert sorted(results) == items and all(results[i][0] == i for i in items)
    pids = [pid for _, pid in results.values()]
    assert max(pids.count(pid) for pid in set(pids)) <= MAX_CALLS
    assert len(set(pids)) > cpus  # fresh processes took over
