"""The Floquet multipliers of a periodic branch's points: serially, in worker processes after the
continuation, or beside it.

:class:`BranchFloquet` decides once per branch, from the cost of one evaluation at the start orbit:

- cheap points (the paper's model: milliseconds): serial, or in worker processes after the
  continuation when the serial estimate exceeds :data:`~casquealer.core.process_map.PARALLEL_ABOVE`
  (:func:`~casquealer.core.process_map.map_points`);
- expensive points (large matrix models: above
  :data:`~casquealer.core.process_map.BACKGROUND_ABOVE` each): worker processes forked before the
  continuation receive every point as the engine accepts it (:class:`~casquealer.core.process_map.BackgroundMap`),
  so that the stability runs on the other cores while the branch is continued; after it, the
  points they have not seen are sent too and all are collected.

A worker evaluates ``E.method.point_floquet(E, x, data)`` with the equations ``E`` of the branch's
start (points on other discretisations, e.g. a re-adapted collocation mesh, are evaluated after the
continuation in this process), and with the data the engine stores for x (``E.update_data(x)``):
a result whose data differ from the stored ones is evaluated again here, so the results are those of
the serial loop. With the workers beside the continuation, the branch's ``continuation_time`` includes
their competition for the cores and ``floquet_time`` counts what is left after it.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Sequence

import numpy as np

from casquealer.core import process_map
from casquealer.core.process_map import BackgroundMap, map_points, resolve_workers

__all__ = ["BranchFloquet"]


def _same_data(a: Any, b: Any) -> bool:
    if a is b:
        return True
    try:
        return bool(np.array_equal(np.asarray(a), np.asarray(b)))
    except (TypeError, ValueError):
        return False


class BranchFloquet:
    """The Floquet multipliers of one branch's points (module docstring).

    Parameters
    ----------
    E0 : PeriodicEquations
        The equations of the branch's start.
    x0, data0 : ndarray
        The start orbit and its data (the cost probe; its result is kept for the first point).
    workers : int or None
        ``ContinuationOptions.stability_workers``.
    """

    def __init__(self, E0, x0: np.ndarray, data0: Any, workers: int | None):
        self.E0 = E0
        self.workers = resolve_workers(workers)
        self.background: BackgroundMap | None = None
        self.known: dict = {}
        if self.workers < 2:
            return
        t0 = time.perf_counter()
        try:
            probe = E0.method.point_floquet(E0, x0, data0)
        except Exception:  # no multipliers at the start (an equilibrium-like orbit): decide later
            return
        if time.perf_counter() - t0 > process_map.BACKGROUND_ABOVE:
            self.known[np.asarray(x0, float).tobytes()] = (data0, probe)
            self.background = BackgroundMap(self._evaluate, self.workers)

    def _evaluate(self, item):
        """In a worker: (the data used, the multipliers) of one point."""
        x, data = item
        d = self.E0.update_data(x) if data is None else data
        return d, self.E0.method.point_floquet(self.E0, x, d)

    def submit(self, E, x: np.ndarray) -> None:
        """A point the engine accepts on equations E: sent to the workers (when they run and E is E0)."""
        if self.background is not None and E is self.E0:
            self.background.submit(np.asarray(x, float).tobytes(), (np.array(x, float), None))

    def results(self, X: Sequence[np.ndarray], datas: Sequence, eq_list: Sequence,
                skip: Callable[[int], bool]) -> tuple[list, dict]:
        """(FloquetResult or None per point, {"workers": processes used, "serial": points evaluated
        here}); ``skip(i)``: no multipliers at point i (None)."""
        def here(i):
            return None if skip(i) else self.E0.method.point_floquet(eq_list[i], X[i], datas[i])

        if self.background is None:
            return map_points(here, range(len(X)), self.workers)
        keys = [np.asarray(x, float).tobytes() for x in X]
        for i, key in enumerate(keys):
            if not skip(i) and eq_list[i] is self.E0 and key not in self.known:
                self.background.submit(key, (np.array(X[i], float), datas[i]))
        out, serial = [], 0
        for i, key in enumerate(keys):
            got = None
            if skip(i):
                out.append(None)
                continue
            if eq_list[i] is self.E0:
                if key in self.known:
                    got = self.known[key]
                elif key in self.background:
                    got = self.background.result(key)
            if got is not None and _same_data(got[0], datas[i]):
                out.append(got[1])
            else:
                out.append(here(i))
                serial += 1
        return out, {"workers": self.workers, "serial": serial, "beside": True}

    def close(self) -> None:
        if self.background is not None:
            self.background.close()
            self.background = None
