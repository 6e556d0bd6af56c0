"""The process's heap set aside from the garbage collector once a graph is built.

CPython's cyclic collector, on a full (generation 2) pass, walks every tracked object; after a
graph process has imported rclpy, numpy, scipy and numba and built its nodes that is ~150 000
objects and ~120 ms on this machine (``bench/gc_pause.py``), a stall of every callback that a
live stream sees as a late output (the 75 ms biofeedback budget, issue 18). ``gc.freeze()``
(https://docs.python.org/3/library/gc.html#gc.freeze, Python >= 3.7) moves every object tracked
at that moment to a permanent generation that no collection visits; objects made afterwards are
collected as before, and frozen ones are still freed when their reference count drops to zero
(only a reference cycle among them stays). Collected first, so no garbage is frozen.
"""

from __future__ import annotations

import gc


def freeze_heap() -> int:
    """Collect, then freeze what survives; returns the number of objects frozen (for the
    node reports: ``gc_frozen``)."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


def thaw_heap(frozen_before: int) -> None:
    """Give the frozen objects back to the collector after a graph that ran inside a longer-lived
    process (tests, a notebook), unless that process had frozen its own heap before the graph
    (``frozen_before``: ``gc.get_freeze_count()`` then), so a cycle among them is collected."""
    if frozen_before == 0:
        gc.unfreeze()
