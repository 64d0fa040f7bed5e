"""simulate_batch against simulate: every run of a batch is the serial run from its start.

A law's command is one function whichever path runs it; what differs is the
loop around it: ``simulate`` (one run, its plant and recorder), the compiled
loop of ``simulate_batch`` (``kernel="numba"``: every run's command, twist,
pose step and series in one compiled function, in blocks of runs) and its
numpy loop (``kernel="numpy"``: the commands of a step, then the plant step in
numpy over the batch). They must agree bit for bit on every series, every flag
and every metric (command times aside), for random robots, references,
starts, gains, both priorities and several block sizes. (Bit for bit, not
merely within 1e-9: an unstable closed loop, such as ``clip`` on a nearly
singular robot, amplifies any rounding difference to centimetres within two
seconds.) Refusals (an overflowing command, a non-finite reference) give the
same error from both kernels.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from factories import paper_reference, poses, references, robots, volksbot
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from qpguide import make_controller, simulate
from qpguide.errors import NonFiniteInputError, OptionError, SizeLimitError
from qpguide.guidance.batch import batchable
from qpguide.guidance.registry import available_controllers, batch_options
from qpguide.metrics import batch_series, compute_metrics, series_metrics
from qpguide.references import RefSample
from qpguide.sim import batch_kernel
from qpguide.sim.batch import KERNELS, simulate_batch

BATCHABLE = ("unsaturated", "clip", "scale", "sigma", "exact")
"""The closed-form laws (the registry says they have a batched form:
test_the_registry_knows_the_batched_laws)."""

SERIES = ("pose", "ref_r", "ref_rdot", "ref_phi", "ref_phidot", "e_r", "e_phi", "qdot_cmd",
          "qdot", "twist")


def _assert_same_run(serial, batched, what: str) -> None:
    for name in (*SERIES, "weights", "capacities", "saturated"):
        a, b = getattr(serial, name), getattr(batched, name)
        assert a.shape == b.shape, (what, name)
        np.testing.assert_array_equal(b, a, err_msg=f"{what}: {name}")
    assert serial.task_names == batched.task_names
    for key in ("robot", "controller", "priority", "plant"):
        assert serial.meta[key] == batched.meta[key], (what, key)
    assert serial.meta["controller_options"] == batched.meta["controller_options"], what


def _assert_same_metrics(a, b, what: str) -> None:
    for k, va in a.as_dict().items():
        vb = b.as_dict()[k]
        if k.startswith("cmd_time"):
            continue
        if isinstance(va, float) and math.isnan(va):
            assert math.isnan(vb), (what, k)
        else:
            assert va == vb, (what, k, va, vb)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robot=robots(), reference=references(), starts=st.lists(poses(), min_size=1, max_size=5),
       law=st.sampled_from(BATCHABLE), priority=st.sampled_from(["position", "heading"]),
       gains=st.lists(st.tuples(st.floats(0.2, 8.0), st.floats(0.2, 8.0), st.floats(0.3, 1.0)),
                      min_size=5, max_size=5), block=st.sampled_from([1, 2, 256]))
@pytest.mark.parametrize("kernel", KERNELS)
def test_batch_equals_serial_runs(kernel, robot, reference, starts, law, priority,
                                  gains, block) -> None:
    B = len(starts)
    kr = np.array([g[0] for g in gains[:B]])
    kphi = np.array([g[1] for g in gains[:B]])
    c1 = np.array([g[2] for g in gains[:B]]) if law in ("sigma", "exact") else None
    default = batch_kernel.BLOCK
    batch_kernel.BLOCK = block  # runs advanced together (a block of B: step by step)
    try:
        batch = simulate_batch(robot, make_controller(law, robot, priority=priority),
                               reference, np.array(starts), 2.0, 0.01, kr=kr, kphi=kphi,
                               c1=c1, kernel=kernel)
    finally:
        batch_kernel.BLOCK = default
    metrics = series_metrics(batch_series(batch))
    for i, start in enumerate(starts):
        opts = {} if c1 is None else {"c1": float(c1[i])}
        serial = simulate(robot, make_controller(law, robot, priority=priority, kr=kr[i],
                                                 kphi=kphi[i], **opts),
                          reference, start, 2.0, 0.01)
        what = f"{law}/{priority} run {i} of {B}"
        _assert_same_run(serial, batch.result(i), what)
        _assert_same_metrics(compute_metrics(serial), metrics[i], what)


@pytest.mark.parametrize("kernel", KERNELS)
def test_matrix_gain_and_the_metrics_mode(kernel: str) -> None:
    """A 2x2 ``Kr`` per run; ``record="metrics"`` gives the same metrics, no series."""
    robot = volksbot()
    ref = paper_reference()
    starts = np.array([[-1.0, -1.0, math.pi / 2], [1.0, 0.0, 0.0], [0.3, -0.4, 2.5]])
    kr = np.array([[[2.0, 0.3], [0.3, 1.0]], [[1.0, 0.0], [0.0, 3.0]], [[4.0, -1.0], [-1.0, 2.0]]])
    law = make_controller("exact", robot, priority="heading")
    full = simulate_batch(robot, law, ref, starts, 5.0, kr=kr, kernel=kernel)
    lean = simulate_batch(robot, law, ref, starts, 5.0, kr=kr, record="metrics", kernel=kernel)
    for i in range(3):
        serial = simulate(robot, make_controller("exact", robot, priority="heading",
                                                 kr=kr[i]), ref, starts[i], 5.0)
        _assert_same_run(serial, full.result(i), f"run {i}")
    for a, b in zip(series_metrics(batch_series(full)), series_metrics(batch_series(lean)),
                    strict=True):
        _assert_same_metrics(a, b, "metrics mode")
    with pytest.raises(OptionError, match="record='full'"):
        lean.result(0)


def test_the_registry_knows_the_batched_laws() -> None:
    """The closed-form laws declare their batched form, with the options a batch varies;
    the optimisers have none."""
    assert {n for n in available_controllers() if batch_options(n) is not None} == set(BATCHABLE)
    assert batch_options("sigma") == batch_options("exact") == ("c1",)
    assert batch_options("clip") == ()
    assert batch_options("lexqp") is None and batch_options("mpc") is None


def test_batches_only_the_closed_forms() -> None:
    robot = volksbot()
    assert batchable(make_controller("sigma", robot))
    assert not batchable(make_controller("exact", robot, a_max=20.0))
    assert not batchable(make_controller("lexqp", robot))
    with pytest.raises(OptionError, match="no batched form"):
        simulate_batch(robot, make_controller("lexqp", robot), paper_reference(),
                       np.zeros((2, 3)), 1.0)


def test_bad_batches_are_refused() -> None:
    robot = volksbot()
    law = make_controller("sigma", robot)
    ref = paper_reference()
    with pytest.raises(OptionError, match=r"\(B, 3\)"):
        simulate_batch(robot, law, ref, np.zeros((2, 2)), 1.0)
    with pytest.raises(NonFiniteInputError, match=r"poses0\[1\]"):
        simulate_batch(robot, law, ref, [[0, 0, 0], [0, math.nan, 0]], 1.0)
    with pytest.raises(OptionError, match="kphi: must be one value per run"):
        simulate_batch(robot, law, ref, np.zeros((2, 3)), 1.0, kphi=[1.0, 2.0, 3.0])
    with pytest.raises(OptionError, match="kr"):
        simulate_batch(robot, law, ref, np.zeros((2, 3)), 1.0, kr=[1.0, -2.0])
    with pytest.raises(OptionError, match="c1"):
        simulate_batch(robot, law, ref, np.zeros((2, 3)), 1.0, c1=[1.0, 1.5])
    with pytest.raises(OptionError, match="c1"):
        simulate_batch(robot, make_controller("clip", robot), ref, np.zeros((2, 3)), 1.0,
                       c1=[1.0, 1.0])
    with pytest.raises(OptionError, match="record"):
        simulate_batch(robot, law, ref, np.zeros((2, 3)), 1.0, record="some")
    with pytest.raises(SizeLimitError, match="record='metrics'"):
        simulate_batch(robot, law, ref, np.zeros((20000, 3)), 100.0, 0.01)


def test_default_kernel_and_step_time() -> None:
    """``kernel=None`` takes numba; each step's time is the loop's wall time over K."""
    robot = volksbot()
    law = make_controller("sigma", robot)
    batch = simulate_batch(robot, law, paper_reference(), np.zeros((4, 3)), 1.0)
    assert batch.kernel == "numba"
    assert batch.step_time.shape == (100,)
    assert np.all(batch.step_time == batch.step_time[0]) and batch.step_time[0] > 0.0
    assert batch.solve_time.shape == (100, 4)
    assert KERNELS == ("numpy", "numba")
    with pytest.raises(OptionError, match=r"kernel: unknown value 'c'; use one of numpy, numba"):
        simulate_batch(robot, law, paper_reference(), np.zeros((2, 3)), 1.0, kernel="c")


@pytest.mark.parametrize("law", ["sigma", "exact"])
def test_a_batch_of_many_blocks(law) -> None:
    """600 runs (three blocks of the compiled loop) from the bench's random starts: the
    two kernels agree on every metrics series."""
    rng = np.random.default_rng(7)
    r, a = rng.uniform(0.5, 2.0, 600), rng.uniform(-math.pi, math.pi, 600)
    starts = np.column_stack([1.0 + r * np.cos(a), r * np.sin(a),
                              rng.uniform(-math.pi, math.pi, 600)])
    robot = volksbot()
    c1 = rng.uniform(0.3, 1.0, 600)
    controller = make_controller(law, robot, priority="heading")
    a_, b_ = (simulate_batch(robot, controller, paper_reference(), starts, 2.0, c1=c1,
                             record="metrics", kernel=k) for k in ("numpy", "numba"))
    for name in ("e_r", "e_phi", "load", "saturated", "change_load", "change_peak",
                 "final_pose"):
        np.testing.assert_array_equal(getattr(b_, name), getattr(a_, name), err_msg=name)
    for i, (ma, mb) in enumerate(zip(series_metrics(batch_series(a_)),
                                     series_metrics(batch_series(b_)), strict=True)):
        _assert_same_metrics(ma, mb, f"{law}, run {i}")


def _refusal(robot, law, reference, starts, kernel, **kw) -> str:
    with pytest.raises(NonFiniteInputError) as info:
        simulate_batch(robot, law, reference, starts, 1.0, kernel=kernel, **kw)
    return str(info.value)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@pytest.mark.parametrize("law", BATCHABLE)
def test_overflow_is_refused_by_both_kernels(law) -> None:
    """Finite inputs whose command overflows: the same error, naming the same run."""
    robot = volksbot()
    controller = make_controller(law, robot, priority="heading")
    starts = np.array([[0.0, 0.0, 0.0], [1e308, 0.0, 0.0], [0.0, -1e308, 1.0]])
    ref = paper_reference()
    numpy_msg = _refusal(robot, controller, ref, starts, "numpy")
    assert "non-finite command of run 1 of the batch" in numpy_msg
    assert _refusal(robot, controller, ref, starts, "numba") == numpy_msg


@pytest.mark.parametrize("block", [1, 2, 256])
def test_the_first_overflow_in_time_is_reported(monkeypatch, block) -> None:
    """Runs that overflow at different steps: the earliest step is reported (and, within
    it, the first run), whatever the blocks of runs of the compiled loop."""
    robot = volksbot()
    controller = make_controller("unsaturated", robot)
    # Kr = 1e300: a small error gives a finite command that throws the robot 1e298 m away
    # (overflow at step 1); an error of 1e10 m overflows at once (step 0)
    starts = np.array([[0.0, 0.0, 0.0], [1.1, 0.0, 0.0], [1.0, 0.0, 0.0], [1e10, 0.0, 0.0],
                       [1e10, 0.0, 0.0]])
    kr = np.array([1.0, 1e300, 1.0, 1e300, 1e300])
    monkeypatch.setattr(batch_kernel, "BLOCK", block)
    messages = [_refusal(robot, controller, paper_reference(), starts, k, kr=kr)
                for k in ("numpy", "numba")]
    assert "run 3 of the batch" in messages[0]
    assert messages[1] == messages[0]
    for kernel in ("numpy", "numba"):  # only the run that overflows at step 1
        assert "run 1 of the batch" in _refusal(robot, controller, paper_reference(),
                                                starts[:3], kernel, kr=kr[:3])


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_non_finite_reference_is_refused_by_both_kernels() -> None:
    """A reference sample that turns NaN: the same error at the same instant; an overflow
    at an earlier step is reported first."""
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
