"""simulate_batch against simulate: every run of a batch is the serial run from its start.

The serial laws (plain Python on floats) and the batched ones (numpy over the
batch, and the compiled kernel where numba is installed) are independent
implementations of the same equations, with the same operations in the same
order; they must agree bit for bit on every series, every flag and every
metric (command times aside), for random robots,
references, starts, gains and both priorities. (Bit for bit, not merely
within 1e-9: an unstable closed loop, such as ``clip`` on a nearly singular
robot, amplifies any rounding difference to centimetres within two seconds.)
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
from qpguide.guidance import compiled
from qpguide.guidance.batch import BATCHABLE, batchable
from qpguide.metrics import batch_series, compute_metrics, series_metrics
from qpguide.sim.batch import simulate_batch

KERNELS = ["numpy", pytest.param("numba", marks=pytest.mark.skipif(
    not compiled.available(), reason="numba is not installed"))]
"""Both paths of simulate_batch, each held to simulate (the numba kernel also to the numpy
path, in tests/test_batch_kernel.py)."""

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
                      min_size=5, max_size=5))
@pytest.mark.parametrize("kernel", KERNELS)
def test_batch_equals_serial_runs(kernel, robot, reference, starts, law, priority,
                                  gains) -> None:
    B = len(starts)
    kr = np.array([g[0] for g in gains[:B]])
    kphi = np.array([g[1] for g in gains[:B]])
    c1 = np.array([g[2] for g in gains[:B]]) if law in ("sigma", "exact") else None
    batch = simulate_batch(robot, make_controller(law, robot, priority=priority), reference,
                           np.array(starts), 2.0, 0.01, kr=kr, kphi=kphi, c1=c1,
                           kernel=kernel)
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
