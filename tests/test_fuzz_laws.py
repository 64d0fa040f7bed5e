"""Every registered law at numerical extremes (hypothesis).

Random robots of 3 to 40 wheels (any layout, hub angles, roller angles within
80 deg of an omni wheel, radii and speed limits over the decades the loaders
accept), conditioning up to the refusal threshold, gains and periods over many
decades, poses up to 1e6 m away (and 1e200 m for the refusal path). Each case
must end in a clean :class:`~qpguide.errors.QpguideError` or a finite command
within the wheel limits (``"unsaturated"`` is unbounded by design: finite
only).

The default run is small (6 x 28 + 12 = 180 cases); ``-m slow`` runs
many more.
"""

from __future__ import annotations

import math
import warnings
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qpguide
from qpguide.errors import QpguideError, SingularRobotError, SolverFallbackWarning
from qpguide.robot.model import Robot, Wheel

OUTCOMES: Counter[str] = Counter()
"""Outcome counts of this run of the module (printed at the end of the module with ``-s``)."""

LAWS = tuple(n for n in qpguide.available_controllers() if n != "mpc")


def _log(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0 ** e)


@st.composite
def extreme_robots(draw: st.DrawFn, max_wheels: int = 40) -> tuple[list[Wheel], Robot | None]:
    """Wheels, and the robot if it is accepted (``None``: refused as singular)."""
    n = draw(st.integers(3, max_wheels))
    wheels = []
    for _ in range(n):
        d = draw(_log(1e-2, 9.0))
        a = draw(st.floats(-math.pi, math.pi))
        wheels.append(Wheel(
            position=(d * math.cos(a) * 0.7, d * math.sin(a) * 0.7),
            hub_axis_deg=draw(st.floats(-180.0, 180.0)),
            gamma_deg=draw(st.floats(-80.0, 80.0)),
            radius=draw(_log(1e-3, 2.0)),
            qdot_max=draw(_log(1e-3, 1e4)),
        ))
    try:
        return wheels, Robot.from_wheels("fuzz", wheels)
    except SingularRobotError:
        probe = Robot.from_wheels("fuzz", wheels, analysis_only=True)
        assert probe.singular
        return wheels, None


@st.composite
def near_threshold_robots(draw: st.DrawFn) -> tuple[list[Wheel], Robot | None]:
    """A mecanum layout with one roller angle ``90 - 10^-e`` deg: cond(J) from 1e1 to
    about 1e9, across :data:`~qpguide.robot.analysis.MAX_CONDITION`."""
    g = 90.0 - 10.0 ** -draw(st.floats(0.0, 7.5))
    r, q = draw(_log(1e-3, 2.0)), draw(_log(1e-3, 1e4))
    wheels = [Wheel((0.2, 0.15), 90.0, g, r, q), Wheel((-0.2, 0.15), 90.0, -45.0, 0.05, 8.7),
              Wheel((-0.2, -0.15), 90.0, 45.0, 0.05, 8.7),
              Wheel((0.2, -0.15), 90.0, -45.0, 0.05, 8.7)]
    try:
        return wheels, Robot.from_wheels("near-threshold", wheels)
    except SingularRobotError:
        return wheels, None


@st.composite
def cases(draw: st.DrawFn, laws: tuple[str, ...], max_wheels: int = 40
          ) -> dict[str, object]:
    near = draw(st.integers(0, 4)) == 0  # a fifth of the cases near the refusal threshold
    wheels, robot = draw(near_threshold_robots() if near else extreme_robots(max_wheels))
    far = draw(st.sampled_from([0.0, 1.0, 1e3, 1e6, 1e200]))
    return {
        "robot": robot,
        "law": draw(st.sampled_from(laws)),
        "kr": draw(_log(1e-3, 1e3)),
        "kphi": draw(_log(1e-3, 1e3)),
        "dt": draw(_log(1e-4, 1.0)),
        "priority": draw(st.sampled_from(["position", "heading"])),
        "pose": (far * draw(st.floats(-1.0, 1.0)) + draw(st.floats(-3.0, 3.0)),
                 far * draw(st.floats(-1.0, 1.0)) + draw(st.floats(-3.0, 3.0)),
                 draw(st.floats(-10.0, 10.0))),
        "ref": (draw(_log(0.1, 1e3)), draw(_log(1e-3, 1e2))),
        "t": draw(st.floats(0.0, 100.0)),
    }


def _run(case: dict[str, object], **options: object) -> str:
    robot = case["robot"]
    if robot is None:
        return "refused: singular or ill-conditioned robot"
    assert isinstance(robot, Robot)
    law_name = str(case["law"])
    radius, speed = case["ref"]  # type: ignore[misc]
    ref = qpguide.references.circle(radius=radius, speed=speed, heading=0.3)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SolverFallbackWarning)
            warnings.simplefilter("ignore", RuntimeWarning)
            law = qpguide.make_controller(law_name, robot, priority=case["priority"],
                                          kr=case["kr"], kphi=case["kphi"], **options)
            law.start_run(case["dt"])  # type: ignore[arg-type]
            q = law.command(case["t"], case["pose"], ref)  # type: ignore[arg-type]
            fallbacks = law.fallbacks
    except QpguideError as exc:
        outcome = f"clean {type(exc).__name__}"
    else:
        q = np.asarray(q, dtype=float)
        assert q.shape == (robot.n_wheels,)
        assert np.all(np.isfinite(q)), (law_name, q)
        if law_name != "unsaturated":
            assert np.all(np.abs(q) <= robot.qdot_max * (1 + 1e-9)), (
                law_name, np.abs(q) / robot.qdot_max)
        outcome = "finite command" + (" (solver fallback)" if fallbacks else "")
    return outcome


def _record(case: dict[str, object], outcome: str) -> None:
    OUTCOMES[f"{case['law']}: {outcome}"] += 1


_SETTINGS = {"deadline": None, "derandomize": True,
             "suppress_health_check": [HealthCheck.too_slow, HealthCheck.filter_too_much]}


def _law_case(law: str, max_wheels: int = 40) -> st.SearchStrategy[dict[str, object]]:
    return cases((law,), max_wheels)


@pytest.mark.parametrize("law", LAWS)
def test_laws_at_extremes(law: str) -> None:
    @settings(max_examples=28, **_SETTINGS)  # type: ignore[arg-type]
    @given(_law_case(law))
    def check(case: dict[str, object]) -> None:
        _record(case, _run(case))

    check()


@settings(max_examples=12, **_SETTINGS)  # type: ignore[arg-type]
@given(cases(("mpc",), max_wheels=8), st.integers(1, 3))
def test_mpc_at_extremes(case: dict[str, object], horizon: int) -> None:
    _record(case, _run(case, horizon=horizon, step=0.1))


@pytest.mark.slow
@pytest.mark.parametrize("law", LAWS)
def test_laws_at_extremes_many(law: str) -> None:
    @settings(max_examples=500, **{**_SETTINGS, "derandomize": False})  # type: ignore[arg-type]
    @given(_law_case(law))
    def check(case: dict[str, object]) -> None:
        _record(case, _run(case))

    check()


@pytest.mark.slow
@settings(max_examples=150, **{**_SETTINGS, "derandomize": False})  # type: ignore[arg-type]
@given(cases(("mpc",), max_wheels=12), st.integers(1, 8))
def test_mpc_at_extremes_many(case: dict[str, object], horizon: int) -> None:
    _record(case, _run(case, horizon=horizon, step=0.1))


def teardown_module() -> None:
    total = sum(OUTCOMES.values())
    print(f"\nfuzz outcomes ({total} cases):")
    for key, n in sorted(OUTCOMES.items()):
        print(f"  {n:5d}  {key}")
