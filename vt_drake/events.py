"""A fact of Drake's periodic events that the closed loop and the recorder both rely on."""


def due_but_not_dispatched(t: float, period: float) -> bool:
    """Whether a periodic event (offset 0) is due exactly at stop time ``t`` but Drake has not run it.

    Drake schedules the k-th event at k·period in floating point, which can land just
    above t = k·period (6 · 0.05 = 0.30000000000000004 > 0.3): a simulation stopped at
    t then ends before that event.
    """
    k = round(t / period)
    return abs(t / period - k) < 1e-9 and k * period > t
