"""simulate_batch's compiled kernel against its numpy path: the same runs, bit for bit.

The numpy path (``kernel="numpy"``, :class:`~qpguide.guidance.batch.BatchLaw`)
is the reference, and equals :func:`~qpguide.simulate` bit for bit
(``tests/test_batch.py``). The compiled loop (``kernel="numba"``,
:mod:`qpguide.sim.batch_kernel` over :mod:`qpguide.guidance.compiled`) does the
same operations in the same order, without fastmath (no reordering, no fused
multiply-add) and with the same C library's ``sin``, ``cos``, ``hypot`` and
``fmod``: every series, flag and metric must be equal, not merely close, for
random robots, references, starts, gains, all five laws, both priorities,
both record modes and several block sizes of the kernel (an unstable closed
loop amplifies a last-bit difference to centimetres). Command times differ by
construction (the compiled loop has no per-step time). Refusals (an unknown
kernel, numba missing, an overflowing command, a non-finite reference) give
the numpy path's errors.

The loop is compiled once per process (or loaded from numba's cache): every
call here has its one signature.
"""

from __future__ import annotations

import hashlib
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from factories import ROOT, paper_reference, poses, references, robots, volksbot
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from qpguide import make_controller, simulate
from qpguide.errors import NonFiniteInputError, OptionError
from qpguide.guidance import compiled
from qpguide.guidance.batch import BATCHABLE
from qpguide.metrics import batch_series, compute_metrics, series_metrics
from qpguide.references import RefSample
from qpguide.sim import batch_kernel  # (imports without numba: the functions stay Python)
from qpguide.sim.batch import KERNELS, simulate_batch

pytest.importorskip("numba")

BATCH_SERIES = ("t", "e_r", "e_phi", "load", "saturated", "change_load", "change_peak",
                "final_pose")
FULL_SERIES = ("pose", "qdot_cmd", "twist", "weights", "capacities", "ref_r", "ref_rdot",
               "ref_phi", "ref_phidot")
RUN_SERIES = ("pose", "ref_r", "ref_rdot", "ref_phi", "ref_phidot", "e_r", "e_phi", "qdot_cmd",
              "qdot", "twist", "weights", "capacities", "saturated")


def _assert_same_batch(ref, got, what: str) -> None:
    """Every series, flag and metric of two batches equal (NaN where NaN); not the times."""
    assert (ref.kernel, got.kernel) == ("numpy", "numba"), what
    assert ref.record == got.record, what
    for name in BATCH_SERIES:
        a, b = getattr(ref, name), getattr(got, name)
        assert a.shape == b.shape and a.dtype == b.dtype, (what, name)
        np.testing.assert_array_equal(b, a, err_msg=f"{what}: {name}")
    for i, (ma, mb) in enumerate(zip(series_metrics(batch_series(ref)),
                                     series_metrics(batch_series(got)), strict=True)):
        _assert_same_metrics(ma, mb, f"{what}, run {i}")


def _assert_same_metrics(a, b, what: str) -> None:
    for k, va in a.as_dict().items():
        if k.startswith("cmd_time"):
            continue
        vb = b.as_dict()[k]
        if isinstance(va, float) and math.isnan(va):
            assert isinstance(vb, float) and math.isnan(vb), (what, k, vb)
        else:
            assert va == vb, (what, k, va, vb)


def _both(robot, law, reference, starts, duration, dt=0.01, **kw):
    ref = simulate_batch(robot, law, reference, starts, duration, dt, kernel="numpy", **kw)
    got = simulate_batch(robot, law, reference, starts, duration, dt, kernel="numba", **kw)
    return ref, got


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robot=robots(), reference=references(), starts=st.lists(poses(), min_size=1, max_size=5),
       law=st.sampled_from(BATCHABLE), priority=st.sampled_from(["position", "heading"]),
       gains=st.lists(st.tuples(st.floats(0.2, 8.0), st.floats(0.2, 8.0), st.floats(0.3, 1.0)),
                      min_size=5, max_size=5),
       record=st.sampled_from(["full", "metrics"]), block=st.sampled_from([1, 2, 256]))
def test_kernel_equals_numpy_path(robot, reference, starts, law, priority, gains, record,
                                  block) -> None:
    B = len(starts)
    kr = np.array([g[0] for g in gains[:B]])
    kphi = np.array([g[1] for g in gains[:B]])
    c1 = np.array([g[2] for g in gains[:B]]) if law in ("sigma", "exact") else None
    default = batch_kernel.BLOCK
    batch_kernel.BLOCK = block  # runs advanced together (a block of B: step by step)
    try:
        ref, got = _both(robot, make_controller(law, robot, priority=priority), reference,
                         np.array(starts), 2.0, 0.01, kr=kr, kphi=kphi, c1=c1, record=record)
    finally:
        batch_kernel.BLOCK = default
    _assert_same_batch(ref, got, f"{law}/{priority}/{record}, B = {B}")
    if record == "full":
        for i in range(B):
            a, b = ref.result(i), got.result(i)
            for name in RUN_SERIES:
                np.testing.assert_array_equal(getattr(b, name), getattr(a, name),
                                              err_msg=f"{law} run {i}: {name}")
            assert a.meta == b.meta


@pytest.mark.parametrize("law", BATCHABLE)
def test_kernel_equals_simulate_on_the_paper_start(law) -> None:
    """The kernel against the serial runs themselves (10 s, saturating for seconds), with a
    2x2 ``Kr`` per run, both priorities, every series kept and metrics only."""
    robot = volksbot()
    reference = paper_reference()
    starts = np.array([[-1.0, -1.0, math.pi / 2], [1.0, 0.0, 0.0], [0.3, -0.4, 2.5]])
    kr = np.array([[[2.0, 0.3], [0.3, 1.0]], [[1.0, 0.0], [0.0, 3.0]],
                   [[4.0, -1.0], [-1.0, 2.0]]])
    priorities = ("position", "heading") if law in ("sigma", "exact") else ("position",)
    for priority in priorities:
        controller = make_controller(law, robot, priority=priority)
        full = simulate_batch(robot, controller, reference, starts, 10.0, kr=kr,
                              kernel="numba")
        lean = simulate_batch(robot, controller, reference, starts, 10.0, kr=kr,
                              kernel="numba", record="metrics")
        metrics = series_metrics(batch_series(lean))
        for i in range(len(starts)):
            serial = simulate(robot, make_controller(law, robot, priority=priority, kr=kr[i]),
                              reference, starts[i], 10.0)
            run = full.result(i)
            for name in RUN_SERIES:
                np.testing.assert_array_equal(getattr(run, name), getattr(serial, name),
                                              err_msg=f"{law}/{priority} run {i}: {name}")
            _assert_same_metrics(compute_metrics(serial), metrics[i], f"{law} run {i}")
        with pytest.raises(OptionError, match="record='full'"):
            lean.result(0)


def test_default_kernel_and_step_time() -> None:
    """``kernel=None`` takes numba; each step's time is the loop's wall time over K."""
    robot = volksbot()
    law = make_controller("sigma", robot)
    batch = simulate_batch(robot, law, paper_reference(), np.zeros((4, 3)), 1.0)
    assert batch.kernel == "numba"
    assert batch.step_time.shape == (100,)
    assert np.all(batch.step_time == batch.step_time[0]) and batch.step_time[0] > 0.0
    assert batch.solve_time.shape == (100, 4)


def test_the_cached_loop_is_keyed_by_the_laws_source(monkeypatch) -> None:
    """numba keys a cached loop by its closure: it holds the digest of compiled.py and of
    kinematics.py, whose functions the loop inlines, and of the constants the laws take
    from exact.py and saturation.py, which numba freezes into the machine code (an edit
    of any is compiled, not loaded stale)."""
    from qpguide import saturation
    from qpguide.guidance import exact
    from qpguide.robot import kinematics

    h = hashlib.sha256(Path(compiled.__file__).read_bytes())
    h.update(Path(kinematics.__file__).read_bytes())
    h.update(repr({"RELATIVE_ZERO": exact.RELATIVE_ZERO,
                   "IDLE_TASK": saturation.IDLE_TASK}).encode())
    cells = [c.cell_contents for c in batch_kernel.closed_loop.py_func.__closure__]
    assert h.hexdigest() in cells
    assert batch_kernel.cache_key() == h.hexdigest()
    monkeypatch.setitem(compiled.FROZEN_CONSTANTS, "IDLE_TASK", 0.5)
    assert batch_kernel.cache_key() != h.hexdigest()


def test_bad_kernels_are_refused(monkeypatch) -> None:
    robot = volksbot()
    law = make_controller("exact", robot)
    ref = paper_reference()
    assert KERNELS == ("numpy", "numba")
    with pytest.raises(OptionError, match=r"kernel: unknown value 'c'; use one of numpy, numba"):
        simulate_batch(robot, law, ref, np.zeros((2, 3)), 1.0, kernel="c")
    monkeypatch.setattr(compiled, "available", lambda: False)
    with pytest.raises(OptionError, match=r"pip install 'qpguide\[fast\]'"):
        simulate_batch(robot, law, ref, np.zeros((2, 3)), 1.0, kernel="numba")
    assert simulate_batch(robot, law, ref, np.zeros((2, 3)), 1.0).kernel == "numpy"


def test_without_numba_the_numpy_path_runs() -> None:
    """numba not importable: the module imports, the default is numpy, numba is refused."""
    code = """
import sys
sys.modules["numba"] = None  # import numba raises ImportError
import numpy as np
from qpguide import load_robot, make_controller, simulate_batch
from qpguide.errors import OptionError
from qpguide.guidance import compiled
from qpguide.references import circle
assert not compiled.available()
robot = load_robot(sys.argv[1])
law = make_controller("sigma", robot)
assert simulate_batch(robot, law, circle(1.0, 0.2), np.zeros((2, 3)), 0.1).kernel == "numpy"
try:
    simulate_batch(robot, law, circle(1.0, 0.2), np.zeros((2, 3)), 0.1, kernel="numba")
except OptionError as e:
    assert "qpguide[fast]" in str(e), e
else:
    raise AssertionError("kernel='numba' without numba was not refused")
"""
    done = subprocess.run([sys.executable, "-c", code, str(ROOT / "models" / "volksbot.toml")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def test_without_a_writable_cache_the_kernel_compiles_per_process(tmp_path: Path) -> None:
    """numba finds no place for its cache (a read-only install): the kernel still runs,
    compiled in the process, with the numpy path's results."""
    code = """
import sys
import numpy as np
from qpguide import load_robot, make_controller, simulate_batch
from qpguide.references import circle
robot = load_robot(sys.argv[1])
law = make_controller("exact", robot)
starts = np.array([[-1.0, -1.0, 1.5], [0.5, 0.2, -2.0]])
a = simulate_batch(robot, law, circle(1.0, 0.2), starts, 0.5, kernel=None)
b = simulate_batch(robot, law, circle(1.0, 0.2), starts, 0.5, kernel="numpy")
assert a.kernel == "numba", a.kernel
assert np.array_equal(a.e_r, b.e_r) and np.array_equal(a.final_pose, b.final_pose)
"""
    missing = tmp_path / "no-such-folder" / "cache"
    env = {**os.environ, "NUMBA_CACHE_LOCATOR_CLASSES": "UserProvidedCacheLocator",
           "NUMBA_CACHE_DIR": f"/proc/{missing.name}"}
    done = subprocess.run([sys.executable, "-c", code, str(ROOT / "models" / "volksbot.toml")],
                          capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr


def _refusal(robot, law, reference, starts, kernel) -> str:
    with pytest.raises(NonFiniteInputError) as info:
        simulate_batch(robot, law, reference, starts, 1.0, kernel=kernel)
    return str(info.value)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@pytest.mark.parametrize("law", BATCHABLE)
def test_overflow_is_refused_as_by_the_numpy_path(law) -> None:
    """Finite inputs whose command overflows: the same error, naming the same run."""
    robot = volksbot()
    controller = make_controller(law, robot, priority="heading")
    starts = np.array([[0.0, 0.0, 0.0], [1e308, 0.0, 0.0], [0.0, -1e308, 1.0]])
    ref = paper_reference()
    numpy_msg = _refusal(robot, controller, ref, starts, "numpy")
    assert "non-finite command of run 1 of the batch" in numpy_msg
    assert _refusal(robot, controller, ref, starts, "numba") == numpy_msg


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@pytest.mark.parametrize("block", [1, 2, 256])
def test_the_first_overflow_in_time_is_reported(monkeypatch, block) -> None:
    """Runs that overflow at different steps: the numpy path meets the earliest step first
    (and, within it, the first run); so does the kernel, whatever its blocks of runs."""
    robot = volksbot()
    controller = make_controller("unsaturated", robot)
    # Kr = 1e300: a small error gives a finite command that throws the robot 1e298 m away
    # (overflow at step 1); an error of 1e10 m overflows at once (step 0)
    starts = np.array([[0.0, 0.0, 0.0], [1.1, 0.0, 0.0], [1.0, 0.0, 0.0], [1e10, 0.0, 0.0],
                       [1e10, 0.0, 0.0]])
    kr = np.array([1.0, 1e300, 1.0, 1e300, 1e300])
    monkeypatch.setattr(batch_kernel, "BLOCK", block)
    messages = []
    for kernel in ("numpy", "numba"):
        with pytest.raises(NonFiniteInputError) as info:
            simulate_batch(robot, controller, paper_reference(), starts, 1.0, kr=kr,
                           kernel=kernel)
        messages.append(str(info.value))
    assert "run 3 of the batch" in messages[0]
    assert messages[1] == messages[0]
    # only the run that overflows at step 1
    for kernel in ("numpy", "numba"):
        with pytest.raises(NonFiniteInputError, match="run 1 of the batch"):
            simulate_batch(robot, controller, paper_reference(), starts[:3], 1.0, kr=kr[:3],
                           kernel=kernel)


@pytest.mark.parametrize("law", ["sigma", "exact"])
def test_a_batch_of_many_blocks(law) -> None:
    """600 runs (three blocks of the kernel) from the bench's random starts."""
    rng = np.random.default_rng(7)
    r, a = rng.uniform(0.5, 2.0, 600), rng.uniform(-math.pi, math.pi, 600)
    starts = np.column_stack([1.0 + r * np.cos(a), r * np.sin(a),
                              rng.uniform(-math.pi, math.pi, 600)])
    robot = volksbot()
    ref, got = _both(robot, make_controller(law, robot, priority="heading"), paper_reference(),
                     starts, 2.0, record="metrics", c1=rng.uniform(0.3, 1.0, 600))
    _assert_same_batch(ref, got, f"{law}, 600 runs")


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_non_finite_reference_is_refused_as_by_the_numpy_path() -> None:
    """A reference sample that turns NaN: the same error at the same instant; an overflow
    at an earlier step is reported first, as the numpy path reports it."""
    robot = volksbot()
    law = make_controller("sigma", robot)
    circle = paper_reference()

    def spoiled(t: float) -> RefSample:
        s = circle(t)
        return s._replace(phidot=math.nan) if t > 0.5 else s

    calm = np.zeros((2, 3))
    numpy_msg = _refusal(robot, law, spoiled, calm, "numpy")
    assert "non-finite input at t = 0.51" in numpy_msg
    assert _refusal(robot, law, spoiled, calm, "numba") == numpy_msg
    wild = np.array([[0.0, 0.0, 0.0], [1e308, 0.0, 0.0]])
    numpy_msg = _refusal(robot, law, spoiled, wild, "numpy")
    assert "non-finite command of run 1" in numpy_msg
    assert _refusal(robot, law, spoiled, wild, "numba") == numpy_msg
