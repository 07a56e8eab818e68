"""Independent evaluations spread over worker processes: the Floquet multipliers of a branch's points.

Python's threads do not help here (the eigen-solvers' loops hold the interpreter lock), so the
points go to forked worker processes, which inherit the model, its factorisations' patterns and the
evaluation function as they are in memory (nothing is pickled but the item indices and the results).
:func:`map_points` evaluates serially first and moves the remaining items to ``workers`` processes
only when the serial estimate (time so far per item times the items left) exceeds ``parallel_above``
seconds, so that cheap evaluations, which a process start would only slow down, stay serial.
:class:`BackgroundMap` is the same while the caller goes on: items are submitted as they are made
(the points of a branch while it is continued, so that the stability of large models runs beside
the continuation on the other cores) and collected at the end.
Where the ``fork`` start method does not exist (Windows) or is unsafe (macOS), the map is serial.
The results are identical to the serial ones (the same function on the same data, in its own process).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import time
from typing import Any, Callable, Sequence

from casquealer.core import interrupt

__all__ = ["available_cores", "resolve_workers", "map_points", "BackgroundMap", "PARALLEL_ABOVE", "BACKGROUND_ABOVE"]

#: serial estimate (seconds) above which :func:`map_points` uses worker processes
PARALLEL_ABOVE = 2.0
#: cost of one item (seconds) above which items are worth sending to a :class:`BackgroundMap` as they come
BACKGROUND_ABOVE = 0.05

_task: dict[str, Callable[[Any], Any] | None] = {"fn": None}


def available_cores() -> int:
    """The CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def resolve_workers(workers: int | None) -> int:
    """The number of processes: 1 in a daemonic process (it may not fork children), else ``workers``,
    or (None) the available cores where forking is safe and this process is not a Dask worker (whose
    cores are its scheduler's), else 1."""
    if mp.current_process().daemon:
        return 1
    if workers is not None:
        return int(workers)
    if sys.platform != "linux" or "fork" not in mp.get_all_start_methods() or _inside_dask_worker():
        return 1
    return available_cores()


def _inside_dask_worker() -> bool:
    distributed = sys.modules.get("distributed")
    if distributed is None:
        return False
    try:
        distributed.get_worker()
    except ValueError:
        return False
    return True


def _run(item):
    fn = _task["fn"]
    assert fn is not None
    return fn(item)


def map_points(fn: Callable[[Any], Any], items: Sequence, workers: int | None = None,
               parallel_above: float | None = None) -> tuple[list, dict]:
    """[fn(item) for item in items], the items after the first few in ``workers`` forked processes
    when the serial estimate exceeds ``parallel_above`` seconds (default :data:`PARALLEL_ABOVE`;
    module docstring).

    Returns
    -------
    results : list
        In the order of ``items``.
    info : dict
        ``workers`` (processes used for the rest, 1: all serial) and ``serial`` (items evaluated here).
    """
    n_workers = resolve_workers(workers)
    above = PARALLEL_ABOVE if parallel_above is None else float(parallel_above)
    results: list = []
    t0 = time.perf_counter()
    for item in items:
        interrupt.check()
        results.append(fn(item))
        left = len(items) - len(results)
        if n_workers > 1 and left >= n_workers and \
                (time.perf_counter() - t0) / len(results) * left > above:
            break
    if len(results) == len(items):
        return results, {"workers": 1, "serial": len(items)}
    serial = len(results)
    _task["fn"] = fn
    try:
        with mp.get_context("fork").Pool(min(n_workers, len(items) - serial)) as pool:
            results += pool.map(_run, items[serial:], chunksize=1)
    finally:
        _task["fn"] = None
    return results, {"workers": n_workers, "serial": serial}


class BackgroundMap:
    """fn(item) in ``workers`` processes forked now (they see the program's state as it is now),
    for items submitted while the caller goes on; :meth:`result` waits for one, :meth:`close` ends
    the workers."""

    def __init__(self, fn: Callable[[Any], Any], workers: int):
        _task["fn"] = fn
        try:
            self._pool = mp.get_context("fork").Pool(int(workers))
        finally:
            _task["fn"] = None
        self._pending: dict = {}

    def submit(self, key, item) -> None:
        """Start fn(item), to be collected under ``key``."""
        if key not in self._pending:
            self._pending[key] = self._pool.apply_async(_run, (item,))

    def __contains__(self, key) -> bool:
        return key in self._pending

    def result(self, key):
        """fn(item) of the item submitted under ``key`` (waits for it)."""
        interrupt.check()
        return self._pending.pop(key).get()

    def close(self) -> None:
        self._pool.terminate()
        self._pool.join()
        self._pending.clear()
