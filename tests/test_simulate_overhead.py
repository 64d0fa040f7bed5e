"""The simulator's cheap recording: the same result, bit for bit, as a plain loop.

``simulate`` records the reference samples the law used (``GuidanceLaw.inputs``)
instead of sampling the reference again, writes the series into buffers of C
doubles at once and forms the kinematic plant's twists from the commands at the
end; these tests hold it to a straightforward loop that samples everything anew.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest

from qpguide import make_controller, simulate
from qpguide.guidance.sigma_law import SigmaGuidance
from qpguide.references import RefSample, circle, lemniscate
from qpguide.robot.kinematics import integrate_pose
from qpguide.robot.model import Robot
from qpguide.sim.result import SimResult
from qpguide.tasks import wrap_angle
from tests.factories import PAPER_POSE0, volksbot


def _rigid_twist(P: np.ndarray, q: np.ndarray) -> tuple[float, ...]:
    """``J^+ q``, each row summed wheel by wheel from the first (no fused multiply-add)."""
    out = []
    for row in P.tolist():
        acc = row[0] * float(q[0])
        for a, b in zip(row[1:], q.tolist()[1:], strict=True):
            acc += a * b
        out.append(acc)
    return tuple(out)


def plain_loop(robot: Robot, law, reference, pose0, n: int, dt: float) -> dict[str, np.ndarray]:
    """The kinematic plant and the recording written out, one step at a time."""
    law.start_run(dt)
    pose = tuple(float(v) for v in pose0)
    out: dict[str, list] = {k: [] for k in ("pose", "qdot_cmd", "twist", "weights",
                                            "capacities", "saturated")}
    out["pose"].append(pose)
    for k in range(n):
        q = law.command(k * dt, pose, reference)
        out["qdot_cmd"].append(np.array(q, dtype=float))
        out["weights"].append(law.weights)
        out["capacities"].append(law.capacities)
        out["saturated"].append(law.saturated)
        vx, vy, w = _rigid_twist(robot.J_pinv, q)
        out["twist"].append((vx, vy, w))
        pose = integrate_pose(*pose, vx, vy, w, dt)
        out["pose"].append(pose)
    arrays = {k: np.array(v) for k, v in out.items()}
    t = np.arange(n + 1, dtype=float) * dt
    samples = [reference(float(tk)) for tk in t]
    arrays["t"] = t
    arrays["ref_r"] = np.array([s.r for s in samples], dtype=float)
    arrays["ref_rdot"] = np.array([s.rdot for s in samples], dtype=float)
    arrays["ref_phi"] = np.array([s.phi for s in samples], dtype=float)
    arrays["ref_phidot"] = np.array([s.phidot for s in samples], dtype=float)
    e = arrays["ref_r"] - arrays["pose"][:, :2]
    arrays["e_r"] = np.hypot(e[:, 0], e[:, 1])
    arrays["e_phi"] = np.array([wrap_angle(a) for a in arrays["ref_phi"]
                                - arrays["pose"][:, 2]])
    arrays["qdot"] = arrays["twist"] @ robot.J.T
    return arrays


def assert_same(res: SimResult, expected: dict[str, np.ndarray]) -> None:
    for key, value in expected.items():
        got = getattr(res, key)
        assert got.shape == value.shape, key
        assert np.array_equal(got, value, equal_nan=value.dtype.kind == "f"), key


@pytest.mark.parametrize("name, options", [
    ("unsaturated", {}), ("clip", {}), ("scale", {}), ("sigma", {}), ("sigma", {"c1": 0.8}),
    ("exact", {}), ("exact", {"a_max": 15.0}), ("lexqp", {}), ("lexqp", {"decoupled": True}),
])
@pytest.mark.parametrize("priority", ["position", "heading"])
def test_result_is_the_plain_loop_bit_for_bit(name: str, options: dict, priority: str) -> None:
    robot = volksbot()
    ref = lemniscate(1.0, 0.3, heading_rate=0.4)
    res = simulate(robot, make_controller(name, robot, priority=priority, **options), ref,
                   PAPER_POSE0, 3.0, 0.01)
    expected = plain_loop(robot, make_controller(name, robot, priority=priority, **options),
                          ref, PAPER_POSE0, 300, 0.01)
    assert_same(res, expected)


def test_a_law_that_reports_no_inputs_gets_the_reference_sampled() -> None:
    robot = volksbot()
    ref = circle(1.0, 0.2)
    law = make_controller("mpc", robot, horizon=5)
    assert law.inputs is None
    res = simulate(robot, law, ref, PAPER_POSE0, 0.2, 0.01)
    samples = [ref(float(t)) for t in res.t]
    assert np.array_equal(res.ref_r, np.array([s.r for s in samples]))
    assert np.array_equal(res.ref_phi, np.array([s.phi for s in samples]))


class _Counting:
    """A reference whose every call differs (its position moves by 1e-9 m per call)."""

    def __init__(self) -> None:
        self.calls = 0
        self.base = circle(1.0, 0.2)

    def __call__(self, t: float) -> RefSample:
        self.calls += 1
        s = self.base(t)
        return RefSample((s.r[0] + 1e-9 * self.calls, s.r[1]), s.rdot, s.phi, s.phidot)


class _Logging(SigmaGuidance):
    """``sigma`` that logs the reference sample of each command; every third step it
    leaves its inputs as they were (a law that took no sample of its own time)."""

    def __init__(self, robot: Robot) -> None:
        super().__init__(robot)
        self.seen: list[RefSample | None] = []

    def command(self, t: float, pose: Sequence[float], reference) -> np.ndarray:
        k = len(self.seen)
        if k % 3 == 2:
            self.seen.append(None)
            q = np.zeros(self.robot.n_wheels)
            self.weights = self.capacities = (0.0, 0.0, 0.0, 0.0)
            return q
        q = super().command(t, pose, reference)
        assert self.inputs is not None and self.inputs[0] == t
        self.seen.append(self.inputs[2])
        return q


def test_the_recorded_reference_is_what_the_law_saw() -> None:
    robot = volksbot()
    ref = _Counting()
    law = _Logging(robot)
    res = simulate(robot, law, ref, PAPER_POSE0, 0.3, 0.01)
    n = len(law.seen)
    assert n == 30
    for k, seen in enumerate(law.seen):
        if seen is not None:  # the very sample the law used
            assert res.ref_r[k].tolist() == list(seen.r)
    # the law's 20 samples, then the 10 steps it left out and t_K, in step order
    assert ref.calls == 20 + 10 + 1
    missing = [k for k, s in enumerate(law.seen) if s is None] + [n]
    offsets = np.round((res.ref_r[missing, 0] - [circle(1.0, 0.2)(float(res.t[k])).r[0]
                                                   for k in missing]) / 1e-9)
    assert offsets.tolist() == list(range(21, 32))


class _Buffer(SigmaGuidance):
    """Returns the same array every step, overwritten in place."""

    def __init__(self, robot: Robot) -> None:
        super().__init__(robot)
        self.buffer = np.zeros(robot.n_wheels)

    def command(self, t: float, pose: Sequence[float], reference) -> np.ndarray:
        self.buffer[:] = super().command(t, pose, reference)
        return self.buffer


def test_commands_are_copied_when_a_law_reuses_its_buffer() -> None:
    robot = volksbot()
    ref = circle(1.0, 0.2)
    res = simulate(robot, _Buffer(robot), ref, PAPER_POSE0, 1.0, 0.01)
    expected = simulate(robot, make_controller("sigma", robot), ref, PAPER_POSE0, 1.0, 0.01)
    assert np.array_equal(res.qdot_cmd, expected.qdot_cmd)
    assert len({tuple(r) for r in res.qdot_cmd.tolist()}) > 10


class _Float32(SigmaGuidance):
    """Commands as float32 arrays: the recorder must not take their bytes for float64."""

    def command(self, t: float, pose: Sequence[float], reference) -> np.ndarray:
        return super().command(t, pose, reference).astype(np.float32)


def test_commands_that_are_not_float64_arrays_are_recorded_by_value() -> None:
    robot = volksbot()
    ref = circle(1.0, 0.2)
    res = simulate(robot, _Float32(robot), ref, PAPER_POSE0, 1.0, 0.01)
    law = _Float32(robot)
    law.start_run(0.01)
    for k in (0, 37, 99):
        q = law.command(k * 0.01, tuple(res.pose[k]), ref)
        np.testing.assert_array_equal(res.qdot_cmd[k], np.asarray(q, dtype=float))


class _FiveWeights(SigmaGuidance):
    def command(self, t: float, pose: Sequence[float], reference) -> np.ndarray:
        q = super().command(t, pose, reference)
        self.weights = (*self.weights, 1.0)
        return q


def test_weights_of_the_wrong_length_are_refused() -> None:
    robot = volksbot()
    with pytest.raises(ValueError, match="4 entries"):
        simulate(robot, _FiveWeights(robot), circle(1.0, 0.2), PAPER_POSE0, 0.1, 0.01)


class _FourWheels(SigmaGuidance):
    def command(self, t: float, pose: Sequence[float], reference) -> np.ndarray:
        return np.append(super().command(t, pose, reference), 0.0)


class _NoFlag(SigmaGuidance):
    def command(self, t: float, pose: Sequence[float], reference) -> np.ndarray:
        q = super().command(t, pose, reference)
        self.saturated = None
        return q


class _TextReport(SigmaGuidance):
    def command(self, t: float, pose: Sequence[float], reference) -> np.ndarray:
        q = super().command(t, pose, reference)
        self.capacities = ("full", *self.capacities[1:])
        return q


@pytest.mark.parametrize(("law", "message"), [
    (_FourWheels, "every command must have 3 wheel speeds .*; at step 0 it is"),
    (_TextReport, r"at step 0 capacities = \('full'"),
    (_NoFlag, "saturated must be True or False; at step 0 it is None"),
])
def test_a_report_that_does_not_fit_is_refused_with_the_step(law, message: str) -> None:
    robot = volksbot()
    with pytest.raises(ValueError, match=message):
        simulate(robot, law(robot), circle(1.0, 0.2), PAPER_POSE0, 0.1, 0.01)


def test_dynamic_plant_reference_and_errors_match_a_fresh_sampling() -> None:
    robot = volksbot()
    ref = lemniscate(1.0, 0.3)
    res = simulate(robot, make_controller("exact", robot), ref, PAPER_POSE0, 0.5, 0.01,
                   plant="dynamic")
    samples = [ref(float(t)) for t in res.t]
    assert np.array_equal(res.ref_r, np.array([s.r for s in samples]))
    assert np.array_equal(res.ref_rdot, np.array([s.rdot for s in samples]))
    assert np.array_equal(res.ref_phidot, np.array([s.phidot for s in samples]))
    e_phi = [wrap_angle(s.phi - p) for s, p in zip(samples, res.pose[:, 2], strict=True)]
    assert np.array_equal(res.e_phi, np.array(e_phi))
    assert not math.isnan(float(res.qdot.sum()))
