"""Controller options round-trip through describe(); every bad input is a QpguideError."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import qpguide
from qpguide import available_controllers, make_controller, simulate
from qpguide.guidance.registry import controller_options
from tests.factories import PAPER_POSE0, paper_reference, volksbot, youbot

NON_DEFAULT: dict[str, dict[str, object]] = {
    "unsaturated": {},
    "clip": {},
    "scale": {},
    "sigma": {"c1": 0.7},
    "exact": {"c1": 0.8, "a_max": "traction"},
    "lexqp": {"solver": "daqp-hierarchical", "a_max": [20.0, 30.0, 40.0], "max_iter": 50,
              "traction": True, "solver_options": {"primal_tol": 1e-8}, "decoupled": True},
    "mpc": {"horizon": 6, "step": 0.05, "priority_mode": "lexicographic", "a_max": 25.0,
            "traction": True,
            "time_budget": 0.5, "priority_weight": 500.0, "rate_weight": 0.0,
            "lexicographic_tol": 1e-4, "period": 0.02, "solver_options": {"refine": True},
            "decoupled": True},
}


def test_every_controller_has_its_non_default_options_listed() -> None:
    assert set(NON_DEFAULT) == set(available_controllers())
    for name, opts in NON_DEFAULT.items():  # every option of every law is exercised
        # (bar the nonlinear MPC's, which need CasADi builds: test_mpc rebuilds those)
        skip = {"variant", "solver", "codegen"} if name == "mpc" else set()
        assert set(opts) | skip >= set(controller_options(name)), name


def _described(option: str, value: object, n_wheels: int) -> object:
    """What describe() reports for an option given as ``value``: the JSON form, with one
    ``a_max`` number given per wheel (the form that rebuilds every kind of limit)."""
    if option == "a_max" and isinstance(value, int | float) and not isinstance(value, bool):
        return [float(value)] * n_wheels
    return json.loads(json.dumps(value))


@pytest.mark.parametrize("name", available_controllers())
@pytest.mark.parametrize("variant", ["defaults", "non-default"])
def test_describe_rebuilds_the_controller(name: str, variant: str) -> None:
    """``make_controller(d.pop("name"), robot, **d).describe() == law.describe()``, JSON-able."""
    robot = volksbot()
    opts = {} if variant == "defaults" else dict(NON_DEFAULT[name])
    given = {"priority": "heading", "kr": [[2.0, 0.5], [0.5, 3.0]], "kphi": 1.5, **opts}
    law = make_controller(name, robot, **given)  # type: ignore[arg-type]
    d = law.describe()
    assert json.loads(json.dumps(d)) == d  # JSON-serialisable, and unchanged by JSON
    # Every option, given or not, is described; a given one with the value it was given.
    assert set(controller_options(name)) <= set(d), name
    for option, value in given.items():
        assert option in d, (name, option)
        assert d[option] == _described(option, value, robot.n_wheels), (name, option)
    assert d["kr"] == [[2.0, 0.5], [0.5, 3.0]] and d["kphi"] == 1.5
    args = dict(d)
    rebuilt = make_controller(args.pop("name"), robot, **args)
    assert rebuilt.describe() == d
    if name in ("sigma", "exact"):
        assert d["c1"] == opts.get("c1", 1.0)


def test_a_run_records_exactly_the_options_that_rebuild_it() -> None:
    robot = volksbot()
    law = make_controller("sigma", robot, priority="heading", c1=0.9)
    res = simulate(robot, law, paper_reference(), PAPER_POSE0, 0.2)
    d = dict(res.meta["controller_options"])
    again = make_controller(d.pop("name"), robot, **d)
    b = simulate(robot, again, paper_reference(), PAPER_POSE0, 0.2)
    np.testing.assert_array_equal(res.qdot_cmd, b.qdot_cmd)


@pytest.mark.parametrize("name", ["exact", "lexqp", "mpc"])
@pytest.mark.parametrize("dt", [0.01, 0.05])
def test_acceleration_limit_uses_the_period_of_the_loop(name: str, dt: float) -> None:
    """Built without any period, a law obeys ``a_max`` at any simulate step, and reaches it.

    Before, ``lexqp`` took the period as an option (``dt=0.01``); run by ``simulate`` at
    ``dt = 0.05`` it changed a wheel speed by at most ``a_max * 0.01`` per step: an
    effective limit of a fifth of ``a_max``.
    """
    robot = volksbot()
    a_max = 40.0
    opts = {"horizon": 8} if name == "mpc" else {}
    law = make_controller(name, robot, a_max=a_max, **opts)
    res = simulate(robot, law, paper_reference(), PAPER_POSE0, 3.0, dt)
    steps = np.abs(np.diff(np.vstack([np.zeros(robot.n_wheels), res.qdot_cmd]), axis=0))
    assert steps.max() <= a_max * dt * (1 + 1e-12)
    assert steps.max() >= a_max * dt * (1 - 1e-9)  # the limit binds, at the loop's period
    assert np.all(np.abs(res.qdot_cmd) <= robot.qdot_max)
    # From rest the first command may change by a_max * dt, not more.
    assert np.abs(res.qdot_cmd[0]).max() <= a_max * dt * (1 + 1e-12)


@pytest.mark.parametrize(("call", "named"), [
    (lambda r: make_controller("sigma", r, kphi=-1.0), "kphi"),
    (lambda r: make_controller("sigma", r, kphi=math.nan), "kphi"),
    (lambda r: make_controller("sigma", r, kphi=True), "kphi"),
    (lambda r: make_controller("sigma", r, kr=[[1.0, 2.0], [0.0, 1.0]]), "kr"),
    (lambda r: make_controller("sigma", r, c1=0.0), "c1"),
    (lambda r: make_controller("sigma", r, c1=True), "c1"),
    (lambda r: make_controller("sigma", r, priority="speed"), "priority"),
    (lambda r: make_controller("sigam", r), "'sigam'"),
    (lambda r: make_controller("sigma", r, kphii=2.0), "kphii"),
    (lambda r: make_controller("lexqp", r, solver="gurobi"), "solver"),
    (lambda r: make_controller("lexqp", r, max_iter=2.5), "max_iter"),
    (lambda r: make_controller("lexqp", r, solver_options=[("eps_abs", 1e-6)]),
     "solver_options"),
    (lambda r: make_controller("exact", r, a_max="grip"), "a_max"),
    (lambda r: make_controller("mpc", r, horizon=2.5), "horizon"),
    (lambda r: make_controller("mpc", r, solver_options="fast"), "solver_options"),
    (lambda r: simulate(r, make_controller("sigma", r), paper_reference(), PAPER_POSE0, 1.0,
                        0.3), "dt"),
    (lambda r: simulate(r, make_controller("sigma", r), paper_reference(), PAPER_POSE0, 1.0,
                        -0.01), "dt"),
    (lambda r: simulate(r, make_controller("sigma", r), paper_reference(), PAPER_POSE0, 0.1,
                        plant="dynamic", pose_nois=(0.01, 0.0)), "pose_nois"),
    (lambda r: simulate(r, make_controller("sigma", r), paper_reference(), PAPER_POSE0, 0.1,
                        plant="dynamic", compiled="no"), "compiled"),
    (lambda r: simulate(r, make_controller("sigma", r), paper_reference(), PAPER_POSE0, 0.1,
                        plant="warp"), "plant"),
])
def test_bad_input_raises_a_qpguide_error_that_is_also_a_builtin(call: object,
                                                                 named: str) -> None:
    robot = volksbot()
    with pytest.raises(qpguide.QpguideError) as info:
        call(robot)  # type: ignore[operator]
    assert isinstance(info.value, ValueError | TypeError)
    assert named in str(info.value)  # the message names what was wrong


def test_unknown_option_is_also_a_type_error_and_solver_names_are_options() -> None:
    robot = youbot()
    with pytest.raises(qpguide.UnknownOptionError) as info:
        make_controller("exact", robot, cl=0.5)
    assert isinstance(info.value, TypeError) and isinstance(info.value, qpguide.OptionError)
    assert "c1" in str(info.value)
    with pytest.raises(qpguide.SolverNotFoundError):
        make_controller("lexqp", robot, solver="qpsolvers:not-a-solver")
