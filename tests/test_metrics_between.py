"""Error peaks between guidance instants, on the motor-driven plants' own time grid."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from qpguide import make_controller, simulate
from qpguide.metrics import compute_metrics
from qpguide.references import ConstantHeading, PathHeadingReference, circle
from qpguide.sim.simulate import errors_between
from tests.factories import PAPER_POSE0, volksbot

ROBOT = volksbot()
BUMP = 0.004  # [m]
CENTRE = 0.125  # [s]: between the guidance instants 0.1 and 0.15 s at dt = 0.05
WIDTH = 0.004  # [s]: zero to machine precision 25 ms away, at the guidance instants


@dataclass(frozen=True)
class _Bump:
    """A point that leaves the origin along x for about 20 ms: ``BUMP exp(-((t - c) / w)^2)``."""

    def position(self, t: float) -> tuple[float, float]:
        return (BUMP * math.exp(-((t - CENTRE) / WIDTH) ** 2), 0.0)

    def velocity(self, t: float) -> tuple[float, float]:
        u = (t - CENTRE) / WIDTH
        return (-2.0 * u / WIDTH * BUMP * math.exp(-u * u), 0.0)

    def acceleration(self, t: float) -> tuple[float, float]:
        u = (t - CENTRE) / WIDTH
        return ((4.0 * u * u - 2.0) / WIDTH ** 2 * BUMP * math.exp(-u * u), 0.0)


def test_a_peak_between_guidance_instants_is_seen() -> None:
    """The guidance sees the reference at rest (the bump is under 1e-16 m at its instants),
    so the robot stays put and the error between instants is the bump itself."""
    ref = PathHeadingReference(_Bump(), ConstantHeading(0.0))
    law = make_controller("sigma", ROBOT)
    res = simulate(ROBOT, law, ref, (0.0, 0.0, 0.0), 0.3, 0.05, plant="dynamic")
    assert float(res.e_r.max() - res.e_r[0]) < 1e-15  # the instants alone miss it
    m = compute_metrics(res)
    assert m.growth_e_r == pytest.approx(BUMP, rel=1e-9)  # 0.125 s is a low-level instant
    assert m.peak_e_r == pytest.approx(BUMP, rel=1e-9)
    assert res.meta["peak_e_r_between_time"] == pytest.approx(CENTRE, abs=1e-12)
    kinematic = simulate(ROBOT, make_controller("sigma", ROBOT), ref, (0.0, 0.0, 0.0), 0.3, 0.05)
    assert compute_metrics(kinematic).growth_e_r < 1e-15  # no finer grid on that plant


def test_the_errors_between_are_those_of_the_true_poses() -> None:
    """Against the reference and poses written out."""
    ref = circle(1.0, 0.2)
    K, P, dt = 4, 5, 0.1
    rng = np.random.default_rng(5)
    poses = rng.normal(size=(K, P, 3))
    out = errors_between(ref, poses, dt)
    e_r, e_phi = {}, {}
    for k in range(K):
        for j in range(P):
            t = k * dt + (j + 1) * dt / P
            s = ref(t)
            e_r[t] = math.hypot(s.r[0] - poses[k, j, 0], s.r[1] - poses[k, j, 1])
            e_phi[t] = abs(math.remainder(s.phi - poses[k, j, 2], 2 * math.pi))
    for name, errors in (("e_r", e_r), ("e_phi", e_phi)):
        t_peak = max(errors, key=errors.get)
        assert out[f"peak_{name}_between"] == pytest.approx(errors[t_peak], rel=1e-12)
        assert out[f"peak_{name}_between_time"] == pytest.approx(t_peak, abs=1e-15)


def test_the_peaks_include_the_guidance_instants_and_survive_storage(tmp_path) -> None:
    law = make_controller("sigma", ROBOT, priority="position")
    res = simulate(ROBOT, law, circle(1.0, 0.2), PAPER_POSE0, 1.0, plant="dynamic")
    assert res.meta["peak_e_r_between"] >= float(res.e_r[1:].max()) - 1e-12
    assert res.meta["peak_e_phi_between"] >= float(np.abs(res.e_phi[1:]).max()) - 1e-12
    assert "pose_between" not in res.signals
    m = compute_metrics(res)
    assert m.peak_e_r >= float(res.e_r.max())
    assert m.growth_e_r == pytest.approx(m.peak_e_r - res.e_r[0], abs=0.0)
    path = tmp_path / "run.npz"
    res.to_npz(path, compact=True)
    back = compute_metrics(type(res).from_npz(path))
    for k in ("peak_e_r", "peak_e_phi", "growth_e_r", "growth_e_phi"):
        assert getattr(back, k) == getattr(m, k), k  # meta is kept exactly
