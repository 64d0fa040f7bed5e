"""What the dynamic and the MuJoCo plants share: DC motors behind a low-level loop, and sensing.

::

    guidance   every dt (default 0.01 s)   pose measurement -> qdot_cmd (held)
    low level  every Ts (default 1 ms)     qdot_cmd, measured qdot -> voltages (held)
    physics    inside each Ts              the plant's own integration

The low-level loop gets ``qdot_cmd`` with ``qddot_ref = 0`` and the true wheel speeds
(encoders); the motors are :mod:`qpguide.robot.motor`'s, with supply and driver current
limits, quasi-static (``L = 0``) by default when the electrical time constant is at most
:data:`~qpguide.robot.dynamics.SETTLED_FRACTION` of ``Ts``, inductive otherwise. Sensing
(:mod:`qpguide.sim.sensing`) and actuation timing count whole low-level periods. Every
run records the true pose at every low-level period (``signals["pose_between"]``,
``(K, ticks, 3)``), from which :func:`qpguide.simulate` takes the error peaks between
guidance instants. A non-finite voltage from a low-level loop raises
:class:`~qpguide.errors.NonFiniteInputError` at once (a clip would turn NaN into a bound).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide import validate
from qpguide.errors import NonFiniteInputError, OptionError, QpguideError, SizeLimitError
from qpguide.lowlevel import LOWLEVELS, LowLevelController, make_lowlevel
from qpguide.robot.dynamics import (
    MOTOR_MODELS,
    DynamicModel,
    dynamic_model,
    plant_motor_model,
)
from qpguide.robot.dynparams import DynamicsParams
from qpguide.robot.model import Robot
from qpguide.sim.plants.base import (
    ActuationTiming,
    Plant,
    PlantRun,
    SetpointQueue,
    actuation_timing,
)
from qpguide.sim.sensing import SENSOR_OPTIONS, PoseSensor, SensorOptions, sensor_options
from qpguide.util.jsonable import jsonable

__all__ = ["MotorDrivenPlant", "MotorDrivenRun", "LoopTiming", "DEFAULT_LOWLEVEL",
           "MAX_TICKS_PER_STEP", "check_voltage"]

Array = NDArray[np.float64]

DEFAULT_LOWLEVEL = "pid"
"""What the paper's robot ran."""

MAX_TICKS_PER_STEP = 10_000
"""Most low-level periods per guidance step :meth:`MotorDrivenPlant.timing` accepts; more
is a rate or a period out of scale (:class:`~qpguide.errors.SizeLimitError`)."""


@dataclass(frozen=True)
class LoopTiming:
    """The rates of one run: the low-level period ``Ts`` [s], and in low-level periods the
    guidance step, the pose measurement delay, the actuation delay and the start delay."""

    period: float
    ticks: int
    delay_ticks: int
    actuation_ticks: int = 0
    start_ticks: int = 0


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
    params : DynamicsParams, optional
        Parameters replacing the robot's own.
    actuation_delay, start_delay : float
        [s], whole numbers of low-level periods
        (:class:`~qpguide.sim.plants.base.ActuationTiming`).
    pose_noise, delay, seed, **sensing
        The feedback options of :func:`qpguide.sim.sensing.sensor_options`.
    """

    extra_options = SENSOR_OPTIONS

    def __init__(self, robot: Robot, lowlevel: str | LowLevelController | None = None, *,
                 lowlevel_options: Mapping[str, Any] | None = None,
                 lowlevel_rate: float | None = None, motor: str | None = None,
                 pose_noise: Any = (0.0, 0.0), delay: float = 0.0, seed: Any = 0,
                 params: DynamicsParams | None = None, actuation_delay: float = 0.0,
                 start_delay: float = 0.0, **sensing: Any) -> None:
        super().__init__(robot)
        self.actuation: ActuationTiming = actuation_timing(actuation_delay, start_delay)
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
        n = dt / Ts
        if not n <= MAX_TICKS_PER_STEP + 0.5:
            raise SizeLimitError(
                f"lowlevel_rate {self.rate:.6g} Hz ('dynamics.lowlevel.rate' or the plant's "
                f"lowlevel_rate option) with dt = {dt} s makes {n:.6g} low-level "
                f"ticks per guidance step, more than MAX_TICKS_PER_STEP = "
                f"{MAX_TICKS_PER_STEP}; lower the low-level rate or the guidance period dt")
        ticks = validate.whole_multiple(dt, Ts, tol=1e-9 * dt, minimum=1)
        if ticks is None:
            raise OptionError(f"dt = {dt} s is not a whole number of low-level periods "
                              f"{Ts} s (lowlevel_rate {self.rate} Hz); choose rates that divide")
        Ts = dt / ticks
        delay = self.sensing.delay
        delay_ticks = validate.whole_multiple(delay, Ts, tol=1e-9)
        if delay_ticks is None:
            raise OptionError(f"delay: must be a whole number of low-level periods {Ts} s, got "
                              f"{delay}")
        self.sensing.check_period(Ts)
        return LoopTiming(Ts, ticks, delay_ticks,
                          *self.actuation.periods(Ts, "low-level periods"))

    def motor_model(self, Ts: float) -> DynamicModel:
        """The plant's rigid-body model with the run's motor model (module docstring)."""
        motor = plant_motor_model(self.base_model.params, Ts, self.motor)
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
            try:
                self._lowlevels[key] = make_lowlevel(self.lowlevel, model, Ts,
                                                     **self.lowlevel_options)
            except QpguideError as exc:
                # A design that fails here fails for the model: say which file it came from.
                source = str(model.robot.source)
                if source and source not in str(exc):
                    raise type(exc)(f"{source}: {exc}") from None
                raise
        return self._lowlevels[key]

    def describe(self) -> dict[str, Any]:
        return {"plant": self.name, "lowlevel_rate": self.rate,
                **jsonable(self.sensing.describe()), **self.actuation.describe()}


class MotorDrivenRun(PlantRun):
    """What a run of every motor-driven plant shares: the pose sensor, the actuation
    queue (:attr:`setpoints`, ``None`` without actuation timing), the per-step signal
    arrays that the plant's :meth:`advance` fills (``(K, N)``; ``measured`` ``(K, 3)``;
    ``between`` ``(K, ticks, 3)``) and the run's record, for ``n_steps`` guidance steps
    of ``dt`` [s] from ``pose0`` at rest; ``ll`` is reset here."""

    def __init__(self, plant: MotorDrivenPlant, pose0: tuple[float, float, float], dt: float,
                 n_steps: int, timing: LoopTiming, ll: LowLevelController) -> None:
        N = plant.robot.n_wheels
        self.N = N
        self.dt = dt
        self.Ts = timing.period
        self.ticks = timing.ticks
        self.ll = ll
        self.sensor = PoseSensor(plant.sensing, pose0, plant.robot.J_pinv, self.Ts,
                                 timing.delay_ticks)
        K = n_steps
        self.voltage = np.empty((K, N))
        self.current = np.empty((K, N))
        self.torque = np.empty((K, N))
        self.ratio = np.empty((K, N))
        self.measured = np.empty((K, 3))
        self.between = np.empty((K, timing.ticks, 3))
        self.actuation = plant.actuation
        self.setpoints = (SetpointQueue(timing.actuation_ticks, timing.start_ticks, timing.ticks,
                                        [0.0] * N) if plant.actuation.active else None)
        self._k_measured = pose0
        self.zeros = [0.0] * N
        self.volt: list[float] = self.zeros
        self.pose = pose0
        self.twist = (0.0, 0.0, 0.0)
        self.qdot = np.zeros(N)
        ll.reset()

    def measured_pose(self) -> tuple[float, float, float]:
        m = self.sensor.measure()
        self._k_measured = m
        return m

    def record(self, plant: str, motor: str, threshold: float, *, inclusive: bool
               ) -> tuple[dict[str, Any], dict[str, Array]]:
        """The ``meta`` and ``signals`` of every motor-driven plant, with its slip rule: a
        wheel slips where its traction ratio is above ``threshold`` (or at it, ``inclusive``)."""
        ratio = self.ratio
        K = ratio.shape[0]
        peak = float(ratio.max()) if K else 0.0

        def exceeded(value: Any) -> Any:
            return value >= threshold if inclusive else value > threshold

        ll = self.ll
        meta = {
            "plant": plant,
            "lowlevel": ll.name,
            "lowlevel_rate": 1.0 / self.Ts,
            "lowlevel_options": jsonable(ll.describe()),
            "motor": motor,
            **jsonable(self.sensor.options.describe()),
            "traction_peak": peak,
            "traction_exceeded": bool(exceeded(peak)),
            "traction_exceeded_fraction": (float(np.mean(exceeded(ratio.max(axis=1))))
                                           if K else 0.0),
            "wheel_lift": bool(np.isinf(ratio).any()),
            **self.actuation.describe(),
        }
        signals = {"voltage": self.voltage, "current": self.current, "torque": self.torque,
                   "traction_ratio": ratio, "pose_measured": self.measured,
                   "pose_between": self.between}
        return meta, signals


def check_voltage(volt: Any, ll: LowLevelController, t: float) -> None:
    """Raise if a voltage from the low-level loop is not finite."""
    bad = [h for h, v in enumerate(volt) if not math.isfinite(float(v))]
    if bad:
        raise NonFiniteInputError(
            f"low-level loop {ll.name or type(ll).__name__!r}: returned the non-finite "
            f"voltage(s) {[float(volt[h]) for h in bad]} for wheel(s) {bad} at "
            f"t = {t:.6g} s; a low-level loop must return finite voltages [V]")
