"""The ``check-model`` section on dynamics: parameters, derived figures, PID design.

Put together with the other sections by
:func:`qpguide.analysis.model_check.describe_model`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from qpguide.errors import ModelError, OptionError, SizeLimitError
from qpguide.lowlevel.pid_design import design_for_model, design_miss, modal_figures
from qpguide.robot.dynamics import (
    SETTLED_FRACTION,
    DynamicModel,
    dynamic_model,
    joint_space_matrices,
    plant_motor_model,
    plant_substeps,
)
from qpguide.robot.model import Robot

__all__ = ["describe_dynamics"]


def _fmt(a: np.ndarray, unit: str) -> str:
    vals = np.asarray(a, dtype=float)
    if vals.size and np.allclose(vals, vals[0], rtol=1e-12, atol=0):
        return f"{vals[0]:.4g} {unit}".rstrip() + " (every wheel)"
    return ("[" + ", ".join(f"{v:.4g}" for v in vals) + f"] {unit}").rstrip()


def _motor_note(p: Any, Ts: float, motor: str) -> str:
    """Which motor model the PID design is for, and why the plants run it."""
    tau = float(np.max(p.motor.electrical_time_constant))
    ratio = f"L / R = {tau * 1e3:.4g} ms"
    if motor == "quasi_static":
        name = "quasi-static motor model (L = 0)"
        why = f"{ratio} <= {SETTLED_FRACTION:g} Ts" if tau > 0 else "no inductance"
    else:
        name, why = "inductive motor model", f"{ratio} > {SETTLED_FRACTION:g} Ts"
    return (f"for the {name} the dynamic and MuJoCo plants run at {1.0 / Ts:.6g} Hz by "
            f"default ({why}); the gains a run records")


def _other_motor_design(robot: Robot, p: Any, Ts: float, run_motor: str) -> str:
    """The gains of a plant with the other ``motor`` option, ``""`` if there is none."""
    if run_motor == "inductive" or float(np.min(p.motor.inductance)) <= 0.0:
        other = "quasi_static"
    else:
        other = "inductive"
    if other == run_motor:
        return ""
    try:
        g = design_for_model(dynamic_model(robot, motor_model=other), Ts)[0].gains
    except (OptionError, ModelError) as exc:
        return f"    with motor = '{other}': DESIGN FAILED: {exc}"
    return (f"    with the plant option motor = '{other}' the design differs: Kp {g.kp:.4g} "
            f"V s/rad, Ki {g.ki:.4g} V/rad, anti-windup Tt {g.tt * 1e3:.1f} ms (the same "
            "targets on that motor model)")


def describe_dynamics(robot: Robot) -> str:
    """Dynamics parameters, derived figures and the designed low-level loops."""
    if robot.dynamics is None:
        return ("dynamics: none (kinematic studies only; add a [dynamics] section, as in "
                "models/volksbot.toml, for dynamic ones)")
    try:
        model = dynamic_model(robot)
    except ModelError as exc:
        return f"dynamics: INVALID: {exc}"
    p = model.params
    mp = p.motor
    ll = p.lowlevel
    out = ["dynamics (docs/method.md section 6):"]
    out.append(f"  mass {p.mass:.4g} kg, yaw inertia {p.yaw_inertia:.4g} kg m^2 about the "
               f"centre of mass at ({p.com_offset[0]:.4g}, {p.com_offset[1]:.4g}) m, height "
               f"{p.com_height:.4g} m, mu {p.mu:.3g}")
    out.append(f"  wheel spin inertia {_fmt(p.wheel.spin_inertia, 'kg m^2')}, viscous "
               f"{_fmt(p.wheel.viscous_friction, 'N m s/rad')}, Coulomb "
               f"{_fmt(p.wheel.coulomb_friction, 'N m')} (tanh, {p.coulomb_speed:.3g} rad/s)")
    out.append(f"  motor: gear {_fmt(mp.gear_ratio, '')}, efficiency "
               f"{_fmt(mp.gear_efficiency, '')}, kt {_fmt(mp.torque_constant, 'N m/A')}, ke "
               f"{_fmt(mp.back_emf_constant, 'V s/rad')}")
    out.append(f"         R {_fmt(mp.resistance, 'Ohm')}, L {_fmt(mp.inductance, 'H')}, Jm "
               f"{_fmt(mp.rotor_inertia, 'kg m^2')}, {_fmt(mp.supply_voltage, 'V')}, "
               f"current limit {_fmt(mp.current_limit, 'A')}")
    out.append(f"  reflected rotor inertia G^2 Jm {_fmt(mp.reflected_inertia, 'kg m^2')}; "
               f"Iw = {_fmt(p.wheel_inertia, 'kg m^2')}")
    nl = mp.no_load_wheel_speed
    frac = robot.qdot_max / nl
    out.append(f"  no-load wheel speed Vmax / (ke G) {_fmt(nl, 'rad/s')}: qdot_max is "
               f"{100 * float(frac.max()):.1f} % of it"
               + (" (under a tenth: the drive is geared far too fast for the limit)"
                  if float(frac.max()) < 0.1 else ""))
    if not mp.quasi_static:
        tau_e = _fmt(mp.electrical_time_constant * 1e3, "ms")
        out.append(f"  electrical time constant L / R {tau_e}")
    inertia, _ = joint_space_matrices(model, 0.0)
    if not np.all(np.isfinite(inertia)):
        out.append("  joint-space inertia I: INVALID: not finite (fields 'dynamics.mass', "
                   "'dynamics.yaw_inertia', 'dynamics.wheel.spin_inertia', "
                   "'dynamics.motor.rotor_inertia' out of scale)")
        return "\n".join(out)
    ev = np.linalg.eigvalsh(inertia)
    diag = np.diag(inertia)
    off = float(np.max(np.abs(inertia - np.diag(diag))))
    dmin = float(diag.min())
    share = f"{100 * off / dmin:.0f} %" if dmin > 0 else "inf %"
    out.append(f"  joint-space inertia I: diagonal {_fmt(diag, 'kg m^2')}, largest off-diagonal "
               f"{off:.4g} ({share} of the diagonal), eigenvalues "
               + ", ".join(f"{v:.4g}" for v in ev) + " kg m^2"
               + ("" if robot.n_wheels == 3 else " (range-space version, N > 3)"))
    out.append(f"  normal loads at rest {_fmt(model.load_static, 'N')}; traction limit "
               f"mu N {_fmt(p.mu * model.load_static, 'N')}; ground force at the current limit "
               f"{_fmt(mp.torque_gain * mp.current_limit * model.force_per_torque, 'N')}")
    Ts = ll.period

    def substeps(m: DynamicModel) -> str:
        try:
            return str(plant_substeps(m, Ts))
        except (SizeLimitError, ModelError) as exc:
            return f"TOO MANY ({exc})"

    n_qs = substeps(dynamic_model(robot, motor_model="quasi_static"))
    if model.quasi_static:
        steps = f"{n_qs} (quasi-static motors, L = 0)"
    else:
        steps = f"{substeps(model)} (inductive), {n_qs} (quasi-static)"
    out.append(f"  low level at {ll.rate:.6g} Hz; plant RK4 substeps per period: {steps}")
    # the plants design their PI on the motor model they run: check-model gives those gains
    run_motor = plant_motor_model(p, Ts)
    run_model = model if run_motor == model.motor_model else dynamic_model(
        robot, motor_model=run_motor)
    try:
        designs = design_for_model(run_model, Ts)
    except (OptionError, ModelError) as exc:
        out.append(f"  pid: DESIGN FAILED: {exc}")
        return "\n".join(out)
    d = designs[0]
    same = all(np.allclose([x.gains.kp, x.gains.ki, x.gains.kd], [d.gains.kp, d.gains.ki,
                                                              d.gains.kd], rtol=1e-9)
               for x in designs)
    how = ("" if d.method == "phase_margin" else
           "; below the motor's pole, so the PI's zero cancels it and the margin is at least "
           "the target (pole cancellation)")
    out.append(f"  pid (python-control design on the diagonal I_hh = {d.inertia:.4g} kg m^2, "
               f"targets {d.bandwidth:.4g} rad/s bandwidth, {d.phase_margin:.4g} deg phase "
               f"margin{how}; verified on our own frequency grid; {_motor_note(p, Ts, run_motor)}"
               "):")
    for h, x in enumerate(designs if not same else designs[:1]):
        g = x.gains
        who = "every wheel" if same else f"wheel {h + 1}"
        out.append(f"    {who}: Kp {g.kp:.4g} V s/rad, Ki {g.ki:.4g} V/rad, Kd {g.kd:.4g}, "
                   f"anti-windup Tt {g.tt * 1e3:.1f} ms")
        out.append(f"      achieved: {x.achieved.describe()}")
    other = _other_motor_design(robot, p, Ts, run_motor)
    if other:
        out.append(other)
    modes = modal_figures(run_model, d)
    if modes is None:
        out.append("    coupled modes: wheels differ, no modal decoupling to report")
    else:
        out.append("    on the coupled modes of I (decentralised loops, robot at rest):")
        # Modes of one inertia and label (the two translations of a symmetric robot) are one
        # eigenspace: one line, with its dimension.
        shown: list[list[Any]] = []
        for mode in modes:
            alike = [m for m in shown if m[0].label == mode.label
                     and math.isclose(m[0].inertia, mode.inertia, rel_tol=1e-9)]
            if alike:
                alike[0][1] += 1
            else:
                shown.append([mode, 1])
        for mode, count in shown:
            label = mode.label if count == 1 else f"{mode.label} (x{count})"
            out.append(f"      {label:15s} inertia {mode.inertia:.4g} kg m^2: "
                       f"{mode.achieved.describe()}")
        worst = design_miss(d, modes)
        if worst > 0.1:
            out.append(f"    MISSES THE DESIGN by up to {100 * worst:.0f} % on the coupled modes: "
                       "the chassis couples the wheels and a per-wheel PID tuned on I_hh "
                       "cannot see it (computed torque decouples them)")
    out.append(f"  computed_torque: Kd {ll.computed_torque_kd:.4g} 1/s (bandwidth "
               f"{ll.computed_torque_kd:.4g} rad/s on every mode, exact model), rise time "
               f"{math.log(9.0) / ll.computed_torque_kd * 1e3:.1f} ms")
    return "\n".join(out)
