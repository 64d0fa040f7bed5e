"""What the dynamic and the MuJoCo plants share: DC motors behind a low-level loop, and sensing.

::

    guidance   every dt (default 0.01 s)   pose measurement -> qdot_cmd (held)
    low level  every Ts (default 1 ms)     qdot_cmd, measured qdot -> voltages (held)
    physics    inside each Ts              the plant's own integration

The guidance command is held over its period, so the low-level loop gets the
reference ``qdot_cmd`` with ``qddot_ref = 0``: computed torque then uses no
acceleration feedforward (its ``I qddot_ref`` term is zero) and follows each
held step with its ``Kd`` error dynamics, as a servo behind a sampled
guidance law would. The low-level loop sees the true wheel speeds (encoders).

Motors: the same brushed DC motor model (:mod:`qpguide.robot.motor`) on
every plant, with its supply and driver current limits. By default the
quasi-static model (``L = 0``) is used when the electrical time constant is
at most :data:`SETTLED_FRACTION` of the low-level period (the current then
settles inside every period, so the loop cannot see the inductance), the
inductive one otherwise.

Sensing (:mod:`qpguide.sim.sensing`): the guidance sees the pose ``delay``
seconds old (a whole number of low-level periods) plus seeded Gaussian
noise ``pose_noise``.

Every voltage a low-level loop returns is checked: a non-finite one raises
:class:`~qpguide.errors.NonFiniteInputError` at once (a clip would silently
turn NaN into a bound).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide import validate
from qpguide.errors import NonFiniteInputError, OptionError
from qpguide.lowlevel import LowLevelController, make_lowlevel
from qpguide.robot.dynamics import MOTOR_MODELS, DynamicModel, dynamic_model
from qpguide.robot.dynparams import DynamicsParams
from qpguide.robot.model import Robot
from qpguide.sim.plants.base import Plant
from qpguide.sim.sensing import SensorOptions, sensor_options
from qpguide.util.jsonable import jsonable

__all__ = ["MotorDrivenPlant", "LoopTiming", "DEFAULT_LOWLEVEL", "SETTLED_FRACTION"]

DEFAULT_LOWLEVEL = "pid"
"""What the paper's robot ran."""

SETTLED_FRACTION = 0.25
"""Default motor model: quasi-static when ``L / R`` is at most this fraction of the
low-level period (the current then settles to within ``exp(-4) = 2 %`` inside
every period, so the loop cannot see the inductance), inductive otherwise."""


@dataclass(frozen=True)
class LoopTiming:
    """The rates of one run.

    Attributes
    ----------
    period : float
        Low-level period ``Ts`` [s], a whole fraction of the guidance period.
    ticks : int
        Low-level periods per guidance step.
    delay_ticks : int
        Pose measurement delay in low-level periods.
    """

    period: float
    ticks: int
    delay_ticks: int


class MotorDrivenPlant(Plant):
    """Base of the plants whose wheels are driven by DC motors through a low-level loop.

    Parameters
    ----------
    robot : Robot
        With a ``[dynamics]`` section (or ``params``).
    lowlevel : {"pid", "computed_torque"} or LowLevelController, optional
        Default ``"pid"``.
    lowlevel_options : dict, optional
        Keyword arguments of the low-level class (e.g. ``{"bandwidth": 40.0}``
        or ``{"kd": 50.0, "mass_factor": 1.2}``); only with a name.
    lowlevel_rate : float, optional
        Low-level loop rate [Hz]; default from the model file (1 kHz).
    motor : {"inductive", "quasi_static"}, optional
        Default from the electrical time constant (module docstring).
    pose_noise : (float, float)
        Standard deviations of the measured position [m] and heading [rad].
    delay : float
        Pose measurement delay [s], a whole number of low-level periods.
    seed : int
        Seed of the measurement noise.
    params : DynamicsParams, optional
        Parameters replacing the robot's own.
    **sensing
        Feedback options of :func:`qpguide.sim.sensing.sensor_options`.
    """

    def __init__(self, robot: Robot, lowlevel: str | LowLevelController | None = None, *,
                 lowlevel_options: Mapping[str, Any] | None = None,
                 lowlevel_rate: float | None = None, motor: str | None = None,
                 pose_noise: Any = (0.0, 0.0), delay: float = 0.0, seed: Any = 0,
                 params: DynamicsParams | None = None, **sensing: Any) -> None:
        super().__init__(robot)
        self.params = params
        self.base_model = dynamic_model(robot, params, motor_model="quasi_static")
        self.rate = (self.base_model.params.lowlevel.rate if lowlevel_rate is None
                     else validate.positive("lowlevel_rate", lowlevel_rate, "Hz"))
        self.motor = None if motor is None else validate.choice("motor", motor, MOTOR_MODELS)
        if isinstance(lowlevel, LowLevelController):
            if lowlevel.n_wheels != robot.n_wheels:
                raise OptionError(f"lowlevel: the given controller is for {lowlevel.n_wheels} "
                                  f"wheels, the robot has {robot.n_wheels}")
            if lowlevel_options:
                raise OptionError("lowlevel_options: only with a low-level name, not an "
                                  "instance")
            self.lowlevel: str | LowLevelController = lowlevel
        else:
            name = DEFAULT_LOWLEVEL if lowlevel is None else lowlevel
            from qpguide.lowlevel import LOWLEVELS

            self.lowlevel = validate.choice("lowlevel", name, LOWLEVELS)
        if lowlevel_options is not None and not isinstance(lowlevel_options, Mapping):
            raise OptionError(f"lowlevel_options: must be a dict, got "
                              f"{type(lowlevel_options).__name__}")
        self.lowlevel_options = dict(lowlevel_options or {})
        self.sensing: SensorOptions = sensor_options(pose_noise=pose_noise, delay=delay,
                                                     seed=seed, **sensing)
        self._lowlevels: dict[tuple[float, str], LowLevelController] = {}

    # ------------------------------------------------------------ per run
    def timing(self, dt: float) -> LoopTiming:
        """Low-level period and tick counts for guidance period ``dt`` [s].

        Raises
        ------
        OptionError
            ``dt`` is not a whole number of low-level periods, or the delay is not.
        """
        Ts = 1.0 / self.rate
        ticks = round(dt / Ts)
        if ticks < 1 or abs(ticks * Ts - dt) > 1e-9 * dt:
            raise OptionError(f"dt = {dt} s is not a whole number of low-level periods "
                              f"{Ts} s (lowlevel_rate {self.rate} Hz); choose rates that divide")
        Ts = dt / ticks
        delay = self.sensing.delay
        delay_ticks = round(delay / Ts)
        if abs(delay_ticks * Ts - delay) > 1e-9:
            raise OptionError(f"delay: must be a whole number of low-level periods {Ts} s, got "
                              f"{delay}")
        self.sensing.check_period(Ts)
        return LoopTiming(Ts, ticks, delay_ticks)

    def motor_model(self, Ts: float) -> DynamicModel:
        """The plant's rigid-body model with the run's motor model (module docstring)."""
        motor = self.motor
        if motor is None:
            tau_e = self.base_model.params.motor.electrical_time_constant
            motor = "quasi_static" if float(tau_e.max()) <= SETTLED_FRACTION * Ts else "inductive"
        if motor == "quasi_static":
            return self.base_model
        return dynamic_model(self.robot, self.params, motor_model=motor)

    def lowlevel_loop(self, model: DynamicModel, Ts: float) -> LowLevelController:
        """The low-level loop of a run at period ``Ts`` (built once per period and motor model)."""
        if isinstance(self.lowlevel, LowLevelController):
            ll = self.lowlevel
            if abs(ll.period - Ts) > 1e-12 * Ts:
                raise OptionError(f"lowlevel: the given controller runs at {ll.period} s; the "
                                  f"plant needs {Ts} s")
            return ll
        key = (Ts, model.motor_model)
        if key not in self._lowlevels:
            self._lowlevels[key] = make_lowlevel(self.lowlevel, model, Ts,
                                                 **self.lowlevel_options)
        return self._lowlevels[key]

    def describe(self) -> dict[str, Any]:
        return {"plant": self.name, "lowlevel_rate": self.rate,
                **jsonable(self.sensing.describe())}


def check_voltage(volt: Any, ll: LowLevelController, t: float) -> None:
    """Raise if a voltage from the low-level loop is not finite."""
    bad = [h for h, v in enumerate(volt) if not math.isfinite(float(v))]
    if bad:
        raise NonFiniteInputError(
            f"low-level loop {ll.name or type(ll).__name__!r}: returned the non-finite "
            f"voltage(s) {[float(volt[h]) for h in bad]} for wheel(s) {bad} at "
            f"t = {t:.6g} s; a low-level loop must return finite voltages [V]")



def loop_record(plant: str, ll: LowLevelController, Ts: float, motor: str,
                sensing: SensorOptions, traction_ratio: NDArray[np.float64], slipped: float,
                voltage: NDArray[np.float64], current: NDArray[np.float64],
                torque: NDArray[np.float64], pose_measured: NDArray[np.float64]
                ) -> tuple[dict[str, Any], dict[str, NDArray[np.float64]]]:
    """The ``meta`` and ``signals`` every motor-driven plant records.

    Parameters
    ----------
    plant : str
        The plant's name.
    ll : LowLevelController
        The low-level loop that ran.
    Ts : float
        Its period [s].
    motor : str
        Motor model that ran (``"quasi_static"`` or ``"inductive"``).
    sensing : SensorOptions
        The feedback and its options.
    traction_ratio : ndarray, shape (K, N)
        Per guidance step and wheel, the plant's traction ratio.
    slipped : float
        A wheel counts as slipping (``traction_exceeded``) where its ratio is at
        least this.
    voltage, current, torque, pose_measured : ndarray
        The signals of that name, per guidance step.
    """
    K = traction_ratio.shape[0]
    peak = float(traction_ratio.max()) if K else 0.0
    meta = {
        "plant": plant,
        "lowlevel": ll.name,
        "lowlevel_rate": 1.0 / Ts,
        "lowlevel_options": jsonable(ll.describe()),
        "motor": motor,
        **jsonable(sensing.describe()),
        "traction_peak": peak,
        "traction_exceeded": bool(peak >= slipped),
        "traction_exceeded_fraction": (float(np.mean(traction_ratio.max(axis=1) >= slipped))
                                       if K else 0.0),
        "wheel_lift": bool(np.isinf(traction_ratio).any()),
    }
    signals = {"voltage": voltage, "current": current, "torque": torque,
               "traction_ratio": traction_ratio, "pose_measured": pose_measured}
    return meta, signals
