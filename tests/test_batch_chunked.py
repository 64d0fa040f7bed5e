"""``simulate_batch(..., out=FOLDER, chunk=N)``: the batch computed and written in chunks.

The runs read back from disk equal the in-memory batch's bit for bit, whatever the chunk
size; only one chunk is simulated at a time.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from factories import paper_reference, poses, references, robots, volksbot
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qpguide.sim.batch as batch_module
from qpguide import make_controller
from qpguide.errors import OptionError
from qpguide.metrics import batch_series, series_metrics
from qpguide.sim.batch import METRIC_SERIES, StoredBatch, simulate_batch
from qpguide.sim.result import SimResult

ARRAYS = [f.name for f in dataclasses.fields(SimResult)
          if f.name not in ("meta", "signals", "task_names", "fallbacks", "solve_time")]


def _assert_same(a: SimResult, b: SimResult, what: str, size: int | None = None) -> None:
    """Every series equal (NaN where NaN: a law without weights), and the same record;
    ``size``: ``b`` is a run of a chunk of that many runs."""
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert isinstance(y, np.ndarray) and y.dtype == x.dtype, (what, name)
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), (what, name)
    meta = a.meta if size is None else {**a.meta, "batch_size": size}
    assert b.meta == meta and a.task_names == b.task_names, what


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robot=robots(), reference=references(),
       starts=st.lists(poses(), min_size=1, max_size=7),
       law=st.sampled_from(["sigma", "exact", "clip"]),
       priority=st.sampled_from(["position", "heading"]),
       gains=st.lists(st.tuples(st.floats(0.2, 8.0), st.floats(0.2, 8.0), st.floats(0.3, 1.0)),
                      min_size=7, max_size=7),
       chunk=st.integers(1, 8), record=st.sampled_from(["full", "metrics"]))
def test_a_chunked_batch_equals_the_batch_in_memory(robot, reference, starts, law, priority,
                                                    gains, chunk, record) -> None:  # type: ignore[no-untyped-def]
    B = len(starts)
    kr = np.array([g[0] for g in gains[:B]])
    kphi = np.array([g[1] for g in gains[:B]])
    c1 = np.array([g[2] for g in gains[:B]]) if law != "clip" else None
    controller = make_controller(law, robot, priority=priority)
    args = (robot, controller, reference, np.array(starts), 1.0, 0.01)
    mem = simulate_batch(*args, kr=kr, kphi=kphi, c1=c1, record=record)
    with tempfile.TemporaryDirectory() as tmp:
        stored = simulate_batch(*args, kr=kr, kphi=kphi, c1=c1, record=record,
                                out=Path(tmp) / "b", chunk=chunk)
        assert isinstance(stored, StoredBatch) and len(stored) == B
        assert stored.chunk_bounds == [(a, min(a + chunk, B)) for a in range(0, B, chunk)]
        assert np.array_equal(stored.final_pose, mem.final_pose)
        assert np.array_equal(stored.t, mem.t)
        for name in METRIC_SERIES:
            assert np.array_equal(getattr(stored, name), getattr(mem, name)), name
        parts = list(stored.chunks())
        for name in METRIC_SERIES:
            joined = np.concatenate([getattr(p, name) for p in parts], axis=-1)
            assert np.array_equal(joined, getattr(mem, name)), name
        got = [m for p in parts for m in series_metrics(batch_series(p))]
        for a, b in zip(series_metrics(batch_series(mem)), got, strict=True):
            for k, va in a.as_dict().items():
                vb = b.as_dict()[k]
                if k.startswith("cmd_time"):
                    continue
                assert (math.isnan(va) and math.isnan(vb)) if isinstance(va, float) and \
                    math.isnan(va) else va == vb, k
        if record == "full":
            for i in range(B):
                _assert_same(mem.result(i), stored.result(i), f"run {i}")
                part = parts[i // chunk]
                _assert_same(mem.result(i), part.result(i % chunk), f"chunk {i}", len(part))
            _assert_same(mem.result(-1), stored.result(-1), "run -1")
        else:
            with pytest.raises(OptionError, match="record='full'"):
                stored.result(0)


def test_only_one_chunk_is_simulated_at_a_time(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    sizes: list[int] = []
    simulate = batch_module._simulate

    def counted(law, refs, shared, P, *rest):  # type: ignore[no-untyped-def]
        sizes.append(P.shape[0])
        return simulate(law, refs, shared, P, *rest)

    monkeypatch.setattr(batch_module, "_simulate", counted)
    robot = volksbot()
    law = make_controller("sigma", robot)
    starts = np.array([[-1.0, -1.0, 0.1 * k] for k in range(10)])
    stored = simulate_batch(robot, law, paper_reference(), starts, 1.0, out=tmp_path / "b",
                            chunk=4)
    assert sizes == [4, 4, 2]
    doc = json.loads((tmp_path / "b" / "batch.json").read_text())
    assert [(c["start"], c["stop"]) for c in doc["chunks"]] == [(0, 4), (4, 8), (8, 10)]
    assert doc["runs"] == 10 and doc["steps"] == 100 and doc["record"] == "full"
    # a run's series are read from its chunk, runs first on disk
    pose = np.load(tmp_path / "b" / "chunk_00001" / "pose.npy", mmap_mode="r")
    assert pose.shape == (4, 101, 3)
    assert np.array_equal(pose[1], stored.result(5).pose)
    # the default chunk holds as many runs as CHUNK_BYTES: all ten here
    sizes.clear()
    again = simulate_batch(robot, law, paper_reference(), starts, 1.0, out=tmp_path / "b")
    assert sizes == [10] and again.chunk_bounds == [(0, 10)]
    assert not (tmp_path / "b" / "chunk_00001").exists()  # the old batch's chunks are gone


def test_bad_chunks_and_folders_are_refused(tmp_path: Path) -> None:
    robot = volksbot()
    law = make_controller("sigma", robot)
    args = (robot, law, paper_reference(), np.zeros((2, 3)), 0.5)
    with pytest.raises(OptionError, match="chunk: only with out"):
        simulate_batch(*args, chunk=1)
    for bad in (0, -1, 1.5, True):
        with pytest.raises(OptionError, match="chunk: must be a whole number"):
            simulate_batch(*args, out=tmp_path / "b", chunk=bad)  # type: ignore[arg-type]
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    with pytest.raises(OptionError, match="holds files but no stored batch"):
        simulate_batch(*args, out=tmp_path / "busy")
    assert (tmp_path / "busy" / "notes.txt").read_text() == "mine"
