"""The dynamic plant in closed loop: guidance, low-level loop and plant at three rates.

::

    guidance   every dt (default 0.01 s)   pose measurement -> qdot_cmd (held)
    low level  every Ts (default 1 ms)     qdot_cmd, measured qdot -> voltages (held)
    plant      substeps of Ts              rigid body + DC motors, fixed-step RK4

Motors: the inductive model integrates the armature current with RK4 steps of at
most ``L / (2R)``; when ``L / R`` is well below the low-level period the
current settles inside every period and the quasi-static model (``L = 0``)
is the default (``L / R <= SETTLED_FRACTION * Ts``: the Volksbot's, omni4's
and omni6's 0.19 ms against 1 ms; the Robotino's and the youBot's 0.6 ms are
not, so they run inductive, with 4 RK4 substeps per period). On the paper
scenario (Volksbot, circle, sigma law, position priority, 10 s) the two
motor models differ by at most 8.4e-5 m in ``e_r`` with ``pid`` and 3.4e-5 m
with ``computed_torque`` (largest in the first 3 s, while the wheels spin
up), and by under 1 % in the traction peak
(``tests/test_dynamic_sim.py::test_quasi_static_and_inductive_motors_agree``).

The plant step is a CasADi function generated from the same equations as
:func:`qpguide.robot.dynamics.body_dynamics` (:func:`~qpguide.robot.dynamics.casadi_plant_step`),
called through a preallocated buffer, so the Python loop only runs the
low-level law: the 1 kHz loop simulates tens of times faster than real time.

Measurements: the guidance sees the pose ``delay`` seconds old (a whole number
of low-level periods) plus seeded Gaussian noise; the low-level loop sees the
exact wheel speeds (encoders). The robot starts at rest with zero current.

The guidance command is held over its period, so the low-level loop gets
the reference ``qdot_cmd`` with ``qddot_ref = 0``: computed torque then uses
no acceleration feedforward (its ``I qddot_ref`` term is zero) and follows
each held step with its ``Kd`` error dynamics, as a servo behind a sampled
guidance law would.

Every voltage a low-level loop returns is checked: a non-finite one raises
:class:`~qpguide.errors.NonFiniteInputError` at once (a clip would silently
turn NaN into a bound; the plant's clip propagates NaN, see
:mod:`qpguide.robot._ops`).

The result is a :class:`~qpguide.sim.result.SimResult` built by the same
``_assemble`` as the kinematic plant. ``qdot`` and ``twist`` are the values
at ``t_{k+1}``; ``signals`` hold, per guidance step (K rows): ``voltage``
(last applied) [V], ``current`` [A] and ``torque`` [N m] at ``t_{k+1}``,
``traction_ratio`` (peak over the step of demanded ground force over
``mu`` times the normal load, per wheel; > 1 means the tyre would slip) and
``pose_measured`` (what the guidance saw). ``meta`` adds ``traction_peak``
and ``traction_exceeded`` for the whole run, and ``wheel_lift``: a wheel's
normal load fell to zero or below at some period boundary (its traction
ratio is then ``inf``, so ``traction_exceeded`` holds too; the no-slip,
no-tilt model is invalid from there on).
"""

from __future__ import annotations

import math
import numbers
import time
from collections import deque
from collections.abc import Mapping
from typing import Any

import numpy as np

from qpguide.errors import NonFiniteInputError
from qpguide.guidance.base import GuidanceLaw
from qpguide.lowlevel import LowLevelController, make_lowlevel
from qpguide.references import Reference
from qpguide.robot.dynamics import DynamicModel, casadi_plant_step, dynamic_model, plant_substeps
from qpguide.robot.dynparams import DynamicsParams
from qpguide.robot.model import Robot
from qpguide.sim.result import SimResult
from qpguide.sim.simulate import _assemble, _jsonable

__all__ = ["simulate_dynamic", "OPTIONS", "DEFAULT_LOWLEVEL"]

DEFAULT_LOWLEVEL = "pid"
"""What the paper's robot ran."""

OPTIONS = ("lowlevel_options", "lowlevel_rate", "motor", "substeps", "compiled", "pose_noise",
           "delay", "seed", "params")
"""Options of the dynamic plant (keyword arguments of :func:`qpguide.simulate`)."""

SETTLED_FRACTION = 0.25
"""Default motor model: quasi-static when ``L / R`` is at most this fraction of the
low-level period (the current then settles to within ``exp(-4) = 2 %`` inside
every period, so the loop cannot see the inductance), inductive otherwise."""

_STEP_CACHE: dict[tuple[Any, ...], tuple[Any, DynamicModel]] = {}
_STEP_CACHE_SIZE = 16


def _plant_step(model: DynamicModel, period: float, substeps: int, compiled: bool) -> Any:
    """The generated plant step, cached per robot, parameters, motor model and step."""
    key = (id(model.robot), id(model.params), model.motor_model, period, substeps, compiled)
    hit = _STEP_CACHE.get(key)
    if hit is not None and hit[1].robot is model.robot and hit[1].params is model.params:
        return hit[0]
    try:
        fn = casadi_plant_step(model, period, substeps, compiled=compiled)
    except RuntimeError as exc:
        if not compiled:
            raise
        raise RuntimeError(f"compiled=True: CasADi could not compile the plant step ({exc}); "
                           "install a C compiler (gcc) or use compiled=False") from None
    if len(_STEP_CACHE) >= _STEP_CACHE_SIZE:
        _STEP_CACHE.pop(next(iter(_STEP_CACHE)))
    _STEP_CACHE[key] = (fn, model)
    return fn


def _noise(pose_noise: Any) -> tuple[float, float]:
    if isinstance(pose_noise, int | float):
        if pose_noise != 0:
            raise ValueError("pose_noise: give (sigma_position [m], sigma_heading [rad]), "
                             f"got the single number {pose_noise}")
        return 0.0, 0.0
    vals = tuple(float(v) for v in pose_noise)
    if len(vals) != 2 or not all(math.isfinite(v) and v >= 0 for v in vals):
        raise ValueError("pose_noise: must be (sigma_position [m], sigma_heading [rad]), "
                         f"finite and >= 0, got {pose_noise!r}")
    return vals[0], vals[1]


def _substeps(value: Any, model: DynamicModel, Ts: float) -> int:
    """The ``substeps`` option: a whole number >= 1, default :func:`plant_substeps`."""
    if value is None:
        return plant_substeps(model, Ts)
    number = isinstance(value, numbers.Real) and not isinstance(value, bool)
    v = float(value) if number else math.nan
    if not (math.isfinite(v) and v.is_integer() and v >= 1):
        raise ValueError(f"substeps: must be a whole number >= 1 of RK4 steps per low-level "
                         f"period, got {value!r}")
    return int(v)


def _delay_ticks(value: Any, Ts: float) -> tuple[int, float]:
    """The ``delay`` option [s] as low-level periods, checked before any rounding."""
    if not isinstance(value, numbers.Real) or isinstance(value, bool):
        raise ValueError(f"delay: must be a number of seconds, got {value!r}")
    delay = float(value)
    if not (math.isfinite(delay) and delay >= 0):
        raise ValueError(f"delay: must be finite and >= 0 [s], got {value!r}")
    ticks = round(delay / Ts)
    if abs(ticks * Ts - delay) > 1e-9:
        raise ValueError(f"delay: must be a whole number of low-level periods {Ts} s, got "
                         f"{delay}")
    return ticks, delay


def _bad_voltage(volt: Any, ll: LowLevelController, t: float) -> None:
    """Raise if a voltage from the low-level loop is not finite (their sum was not)."""
    bad = [h for h, v in enumerate(volt) if not math.isfinite(float(v))]
    if bad:
        raise NonFiniteInputError(
            f"low-level loop {ll.name or type(ll).__name__!r}: returned the non-finite "
            f"voltage(s) {[float(volt[h]) for h in bad]} for wheel(s) {bad} at "
            f"t = {t:.6g} s; a low-level loop must return finite voltages [V]")


def simulate_dynamic(robot: Robot, controller: GuidanceLaw, reference: Reference,
                     pose0: tuple[float, float, float], n_steps: int, dt: float, *,
                     lowlevel: str | LowLevelController | None = None,
                     **options: Any) -> SimResult:
    """Simulate ``controller`` on the dynamic plant (module docstring).

    Parameters
    ----------
    robot : Robot
        With a ``[dynamics]`` section (or ``params``).
    controller : GuidanceLaw
        Reset first.
    reference : callable
        ``t -> RefSample``.
    pose0 : (x, y, phi)
        Initial pose [m, m, rad]; the robot starts at rest.
    n_steps : int
        Guidance steps ``K``.
    dt : float
        Guidance period [s], a whole number of low-level periods.
    lowlevel : {"pid", "computed_torque"} or LowLevelController, optional
        Default ``"pid"``.
    **options
        ``lowlevel_options`` (dict, keyword arguments of the low-level class,
        e.g. ``{"bandwidth": 40.0}`` or ``{"kd": 50.0, "mass_factor": 1.2}``),
        ``lowlevel_rate`` [Hz] (default from the model file, 1 kHz),
        ``motor`` (``"inductive"`` or ``"quasi_static"``; default quasi-static
        when ``L / R <= SETTLED_FRACTION * Ts``: at 1 kHz the Volksbot, omni4
        and omni6, not the Robotino and the youBot), ``substeps`` (a whole
        number of RK4 steps per low-level period; default from the time
        constants), ``compiled`` (compile the plant step to C,
        :func:`~qpguide.robot.dynamics.casadi_plant_step`; default False),
        ``pose_noise`` ((sigma_position [m], sigma_heading [rad])), ``delay``
        (pose measurement delay [s]), ``seed`` (of the noise), ``params``
        (DynamicsParams replacing the robot's).

    Raises
    ------
    TypeError
        Unknown option.
    ModelError
        Missing or non-physical dynamics parameters.
    ValueError
        Bad option values (non-finite or negative delay, non-integral substeps).
    NonFiniteInputError
        If the low-level loop returns a non-finite voltage, or the plant
        state becomes non-finite.
    """
    unknown = sorted(set(options) - set(OPTIONS))
    if unknown:
        raise TypeError(f"simulate(plant='dynamic'): unknown option(s) {', '.join(unknown)}; "
                        f"options: lowlevel, {', '.join(OPTIONS)}")
    params: DynamicsParams | None = options.get("params")
    base = dynamic_model(robot, params, motor_model="quasi_static")
    rate = options.get("lowlevel_rate")
    rate = base.params.lowlevel.rate if rate is None else float(rate)
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"lowlevel_rate: must be finite and > 0 [Hz], got {rate}")
    Ts = 1.0 / rate
    ticks = round(dt / Ts)
    if ticks < 1 or abs(ticks * Ts - dt) > 1e-9 * dt:
        raise ValueError(f"dt = {dt} s is not a whole number of low-level periods "
                         f"{Ts} s (lowlevel_rate {rate} Hz); choose rates that divide")
    Ts = dt / ticks
    motor = options.get("motor")
    if motor is None:
        tau_e = base.params.motor.electrical_time_constant
        motor = "quasi_static" if float(tau_e.max()) <= SETTLED_FRACTION * Ts else "inductive"
    model = base if motor == "quasi_static" else dynamic_model(robot, params, motor_model=motor)
    if isinstance(lowlevel, LowLevelController):
        ll = lowlevel
        if abs(ll.period - Ts) > 1e-12 * Ts or ll.n_wheels != robot.n_wheels:
            raise ValueError(f"lowlevel: the given controller runs at {ll.period} s for "
                             f"{ll.n_wheels} wheels; the plant needs {Ts} s, "
                             f"{robot.n_wheels} wheels")
        if options.get("lowlevel_options"):
            raise TypeError("lowlevel_options: only with a low-level name, not an instance")
    else:
        name = DEFAULT_LOWLEVEL if lowlevel is None else lowlevel
        ll_opts = options.get("lowlevel_options") or {}
        if not isinstance(ll_opts, Mapping):
            raise TypeError(f"lowlevel_options: must be a dict, got {type(ll_opts).__name__}")
        ll = make_lowlevel(name, model, Ts, **dict(ll_opts))
    n_sub = _substeps(options.get("substeps"), model, Ts)
    sig_r, sig_phi = _noise(options.get("pose_noise", (0.0, 0.0)))
    delay_ticks, delay = _delay_ticks(options.get("delay", 0.0), Ts)
    seed = options.get("seed", 0)
    rng = np.random.default_rng(seed)

    compiled = bool(options.get("compiled", False))
    step = _plant_step(model, Ts, n_sub, compiled)
    N = robot.n_wheels
    # Two buffers that feed each other: tick j reads state[s] and writes state[1 - s],
    # so no array is copied in the loop.
    states = (np.zeros(model.n_states), np.zeros(model.n_states))
    states[0][0:3] = pose0
    peaks = (np.zeros(N), np.zeros(N))
    auxs = (np.zeros(3 * N), np.zeros(3 * N))
    ub = np.zeros(N)
    evals = []
    keep = []
    for a in (0, 1):
        buf, ev = step.buffer()
        buf.set_arg(0, states[a].data)
        buf.set_arg(1, ub.data)
        buf.set_arg(2, peaks[a].data)
        buf.set_res(0, states[1 - a].data)
        buf.set_res(1, auxs[a].data)
        buf.set_res(2, peaks[1 - a].data)
        evals.append(ev)
        keep.append(buf)

    K = n_steps
    pose = np.empty((K + 1, 3))
    pose[0] = pose0
    qdot_cmd = np.empty((K, N))
    qdot = np.empty((K, N))
    twist = np.empty((K, 3))
    n_tasks = len(controller.task_names)
    weights = np.empty((K, n_tasks))
    caps = np.empty((K, n_tasks))
    sat = np.empty(K, dtype=bool)
    solve = np.empty(K)
    voltage = np.empty((K, N))
    current = np.empty((K, N))
    torque = np.empty((K, N))
    ratio = np.empty((K, N))
    measured = np.empty((K, 3))
    history: deque[tuple[float, float, float]] = deque(
        [(pose0[0], pose0[1], pose0[2])] * (delay_ticks + 1), maxlen=delay_ticks + 1)
    zeros = [0.0] * N
    qd = zeros
    volt = zeros
    clock = time.perf_counter
    controller.reset()
    ll.reset()
    s = 0
    aux = auxs[0]
    for k in range(K):
        t = k * dt
        mx, my, mphi = history[0]
        if sig_r or sig_phi:
            e = rng.standard_normal(3)
            mx += sig_r * e[0]
            my += sig_r * e[1]
            mphi += sig_phi * e[2]
        measured[k] = (mx, my, mphi)
        t0 = clock()
        q = controller.command(t, (mx, my, mphi), reference)
        solve[k] = clock() - t0
        qdot_cmd[k] = q
        weights[k] = controller.weights
        caps[k] = controller.capacities
        sat[k] = controller.saturated
        qref = q.tolist()
        peaks[s].fill(0.0)
        for j in range(ticks):
            volt = ll.voltage(qref, zeros, qd)
            if not math.isfinite(sum(volt)):  # one float test per tick; sums may overflow
                _bad_voltage(volt, ll, t + j * Ts)
            ub[:] = volt
            evals[s]()
            aux = auxs[s]
            s ^= 1
            qd = aux[:N].tolist()
            if delay_ticks:
                xn = states[s]
                history.append((float(xn[0]), float(xn[1]), float(xn[2])))
        xb = states[s]
        if not delay_ticks:
            history.append((float(xb[0]), float(xb[1]), float(xb[2])))
        if not math.isfinite(float(xb.sum())):
            raise NonFiniteInputError(
                f"dynamic plant: the state became non-finite at t = {t + dt:.4g} s "
                f"(state {xb.tolist()}); raise 'substeps' or check the dynamics parameters")
        pose[k + 1] = xb[0:3]
        twist[k] = xb[3:6]
        qdot[k] = aux[:N]
        voltage[k] = volt
        current[k] = aux[N:2 * N]
        torque[k] = aux[2 * N:3 * N]
        ratio[k] = peaks[s]
    peak_all = float(ratio.max()) if K else 0.0
    meta = {
        "plant": "dynamic",
        "lowlevel": ll.name,
        "lowlevel_rate": 1.0 / Ts,
        "lowlevel_options": _jsonable(ll.describe()),
        "motor": model.motor_model,
        "substeps": n_sub,
        "compiled": compiled,
        "pose_noise": [sig_r, sig_phi],
        "delay": delay,
        "seed": seed if isinstance(seed, int | None) else repr(seed),
        "traction_peak": peak_all,
        "traction_exceeded": bool(peak_all > 1.0),
        "traction_exceeded_fraction": float(np.mean(ratio.max(axis=1) > 1.0)) if K else 0.0,
        "wheel_lift": bool(np.isinf(ratio).any()),
    }
    signals = {"voltage": voltage, "current": current, "torque": torque,
               "traction_ratio": ratio, "pose_measured": measured}
    return _assemble(robot, controller, reference, dt, pose, qdot_cmd, qdot, twist, weights,
                     caps, sat, solve, meta, signals)
