"""Floquet multipliers of a branch's points in worker processes (core/process_map.py): the same
results as the serial loop."""

import sys

import numpy as np
import pytest

import casquealer as cq
from casquealer.core import process_map

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="worker processes are forked on Linux only")


def test_map_points_keeps_the_order_and_uses_the_workers():
    items = list(range(13))
    out, info = process_map.map_points(lambda i: (i, i * i), items, workers=2, parallel_above=0.0)
    assert out == [(i, i * i) for i in items]
    assert info["workers"] == 2 and 1 <= info["serial"] < len(items)
    # cheap items stay serial at the default threshold
    out, info = process_map.map_points(lambda i: i + 1, items, workers=2)
    assert out == [i + 1 for i in items] and info == {"workers": 1, "serial": len(items)}


def _serial_and_parallel(monkeypatch, threshold: str):
    """The embedded brake's first 12 HB steps with stability, serial and with 2 workers (the
    ``threshold`` of process_map set to 0 so that the workers are used at this size)."""
    model = cq.BrakeModel.embedded(n=200, coupling=1e4)
    hp = cq.cea_hopf_points(model, "kx", (7.5, 7.7), band=(3.0, 7.0), n=2)[0]
    monkeypatch.setattr(process_map, threshold, 0.0)
    runs = []
    for workers in (1, 2):
        opts = cq.ContinuationOptions(max_steps=12, progress=False, stability_workers=workers)
        runs.append(cq.continuation(model, "kx", start=hp, method=cq.HarmonicBalance([1]), bounds=(3, 40),
                                    options=opts))
    serial, parallel = runs
    assert serial.meta["stability_workers"] == 1 and parallel.meta["stability_workers"] == 2
    assert np.array_equal(serial.param, parallel.param)
    assert np.allclose(serial.multipliers, parallel.multipliers, rtol=0, atol=1e-12, equal_nan=True)
    assert list(serial.stability) == list(parallel.stability)
    assert [(s.kind, s.value) for s in serial.special_points] == [(s.kind, s.value) for s in parallel.special_points]
    return serial, parallel


def test_branch_stability_in_workers_equals_the_serial_loop(monkeypatch):
    serial, parallel = _serial_and_parallel(monkeypatch, "PARALLEL_ABOVE")
    assert not parallel.meta["stability_beside_continuation"]


def test_branch_stability_beside_the_continuation_equals_the_serial_loop(monkeypatch):
    # the workers forked before the continuation get the points as they come (large models)
    serial, beside = _serial_and_parallel(monkeypatch, "BACKGROUND_ABOVE")
    assert beside.meta["stability_beside_continuation"] and not serial.meta["stability_beside_continuation"]
    assert beside.meta["stability_points_here"] <= 1 < len(beside.param)  # the workers did the others


def test_stability_workers_is_checked():
    with pytest.raises(cq.ParameterError, match="stability_workers"):
        cq.ContinuationOptions(stability_workers=0).resolved()
