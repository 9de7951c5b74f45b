"""The fact about Drake's periodic events that run_episode and the recorder rely on."""

import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import LeafSystem

from vt_drake.events import due_but_not_dispatched


class Counter(LeafSystem):
    def __init__(self, period):
        super().__init__()
        self.times = []
        self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(0.001, 0.0, lambda context, state: None)  # the plant's steps
        self.DeclarePeriodicPublishEvent(period, 0.0, lambda context: self.times.append(context.get_time()))


@pytest.mark.parametrize("stop", [0.3, 0.7, 1.0, 2.5, 0.35, 0.123])
@pytest.mark.parametrize("period", [0.05, 0.005])
def test_matches_what_drake_dispatches(stop, period):
    counter = Counter(period)
    Simulator(counter).AdvanceTo(stop)
    on_grid = abs(stop / period - round(stop / period)) < 1e-9
    dispatched_at_stop = bool(counter.times) and abs(counter.times[-1] - stop) < 1e-12
    assert due_but_not_dispatched(stop, period) == (on_grid and not dispatched_at_stop)
