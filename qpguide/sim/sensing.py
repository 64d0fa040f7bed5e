"""What the guidance law sees of the pose: feedback, delay and noise.

The options: ``docs/user-guide/sensing.md``. ``"odometry"`` dead-reckons every low-level
period by the twist ``J^+ dq / Ts`` of the wheel-angle increments
(:func:`~qpguide.robot.kinematics.integrate_pose`), from the true pose plus
``estimate_error = (dx, dy, dphi)`` (world frame). With ``"odometry+camera"``, a fix
(the true pose plus seeded noise) arrives ``camera_delay`` after it was taken, is
propagated to the present by the odometry since, and the estimate moves ``camera_gain``
of the way to it. The guidance sees the fed-back pose ``delay`` old, with seeded Gaussian
noise ``pose_noise``.
"""

from __future__ import annotations

import inspect
import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide import validate
from qpguide.errors import OptionError
from qpguide.robot.kinematics import integrate_pose
from qpguide.tasks import wrap_angle

__all__ = ["FEEDBACK", "SensorOptions", "PoseSensor", "sensor_options", "SENSOR_OPTIONS",
           "compose", "relative", "estimate_offset"]

FEEDBACK = ("truth", "odometry", "odometry+camera")
"""Values of the ``feedback`` option."""

Pose = tuple[float, float, float]
Array = NDArray[np.float64]


def _noise_pair(name: str, value: Any) -> tuple[float, float]:
    if isinstance(value, int | float) and not isinstance(value, bool):
        if value != 0:
            raise OptionError(f"{name}: give (sigma_position [m], sigma_heading [rad]), got the "
                              f"single number {value}")
        return 0.0, 0.0
    try:
        vals = tuple(value)
    except TypeError:
        raise OptionError(f"{name}: must be (sigma_position [m], sigma_heading [rad]), got "
                          f"{value!r}") from None
    if len(vals) != 2:
        raise OptionError(f"{name}: must be (sigma_position [m], sigma_heading [rad]), finite "
                          f"and >= 0, got {value!r}")
    return (validate.nonnegative(f"{name}[0]", vals[0], "m"),
            validate.nonnegative(f"{name}[1]", vals[1], "rad"))


def estimate_offset(value: Any) -> tuple[float, float, float]:
    """Validate ``estimate_error``: three finite numbers ``(dx [m], dy [m], dphi [rad])``
    (else an :class:`OptionError`)."""
    try:
        vals = tuple(value)
    except TypeError:
        vals = ()
    if len(vals) != 3:
        raise OptionError(f"estimate_error: must be (dx [m], dy [m], dphi [rad]), got {value!r}")
    return (validate.number("estimate_error[0]", vals[0], unit="m"),
            validate.number("estimate_error[1]", vals[1], unit="m"),
            validate.number("estimate_error[2]", vals[2], unit="rad"))


@dataclass(frozen=True)
class SensorOptions:
    """The validated sensing options of a plant (meaning, units and defaults:
    ``docs/user-guide/sensing.md``)."""

    pose_noise: tuple[float, float]
    delay: float
    seed: int | None
    feedback: str = "truth"
    camera_rate: float = 30.0
    camera_delay: float = 0.0
    camera_noise: tuple[float, float] = (0.0, 0.0)
    camera_gain: float = 1.0
    estimate_error: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def check_period(self, Ts: float) -> None:
        """Check the camera options against the low-level period ``Ts`` [s]."""
        if self.feedback != "odometry+camera":
            return
        if self.camera_rate * Ts > 1.0 + 1e-12:
            raise OptionError(f"camera_rate: {self.camera_rate} Hz is faster than the low-level "
                              f"loop ({1 / Ts:g} Hz); lower it")
        if validate.whole_multiple(self.camera_delay, Ts, tol=1e-9) is None:
            raise OptionError(f"camera_delay: must be a whole number of low-level periods {Ts} "
                              f"s, got {self.camera_delay}")

    def describe(self) -> dict[str, Any]:
        """The options as result metadata."""
        out: dict[str, Any] = {"pose_noise": list(self.pose_noise), "delay": self.delay,
                               "seed": self.seed, "feedback": self.feedback}
        if self.feedback != "truth":
            out["estimate_error"] = list(self.estimate_error)
        if self.feedback == "odometry+camera":
            out.update(camera_rate=self.camera_rate, camera_delay=self.camera_delay,
                       camera_noise=list(self.camera_noise), camera_gain=self.camera_gain)
        return out


def sensor_options(*, pose_noise: Any = (0.0, 0.0), delay: Any = 0.0, seed: Any = 0,
                   feedback: str = "truth", camera_rate: Any = None, camera_delay: Any = None,
                   camera_noise: Any = None, camera_gain: Any = None,
                   estimate_error: Any = (0.0, 0.0, 0.0)) -> SensorOptions:
    """Validate the sensing options (module docstring; :class:`SensorOptions`).

    Raises
    ------
    OptionError
        A bad value, a camera option without ``feedback="odometry+camera"``, or
        a non-zero ``estimate_error`` with ``feedback="truth"``.
    """
    noise = _noise_pair("pose_noise", pose_noise)
    d = validate.nonnegative("delay", delay, "s")
    if seed is not None:
        # An int: the camera's stream is spawned from SeedSequence(seed), which takes no
        # Generator or SeedSequence, and a run must be reproducible from its metadata.
        seed = validate.integer("seed", seed, minimum=0, fix="or None for fresh entropy")
    mode = validate.choice("feedback", feedback, FEEDBACK)
    offset = estimate_offset(estimate_error)
    if mode == "truth" and any(offset):
        raise OptionError(f"estimate_error: {list(offset)} needs an estimate, but "
                          "feedback='truth' feeds back the true pose; use "
                          "feedback='odometry' or 'odometry+camera'")
    camera = {"camera_rate": camera_rate, "camera_delay": camera_delay,
              "camera_noise": camera_noise, "camera_gain": camera_gain}
    given = sorted(k for k, v in camera.items() if v is not None)
    if given and mode != "odometry+camera":
        raise OptionError(f"{', '.join(given)}: only with feedback='odometry+camera', got "
                          f"feedback={mode!r}")
    chosen: dict[str, Any] = {}  # the others keep SensorOptions' defaults
    if camera_rate is not None:
        chosen["camera_rate"] = validate.positive("camera_rate", camera_rate, "Hz")
    if camera_delay is not None:
        chosen["camera_delay"] = validate.nonnegative("camera_delay", camera_delay, "s")
    if camera_noise is not None:
        chosen["camera_noise"] = _noise_pair("camera_noise", camera_noise)
    if camera_gain is not None:
        chosen["camera_gain"] = validate.fraction("camera_gain", camera_gain)
    return SensorOptions(noise, d, seed, mode, estimate_error=offset, **chosen)


SENSOR_OPTIONS: tuple[str, ...] = tuple(inspect.signature(sensor_options).parameters)
"""The keyword options of :func:`sensor_options`, in order."""


def compose(a: Pose, b: Pose) -> Pose:
    """``a o b`` in SE(2): ``b`` expressed in the frame of ``a``, then moved to the world."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2])


def relative(a: Pose, b: Pose) -> Pose:
    """``a^-1 o b``: the pose ``b`` seen from ``a``."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return (c * dx + s * dy, -s * dx + c * dy, b[2] - a[2])


class PoseSensor:
    """The pose measurement of one run (module docstring), from ``pose0`` at rest (the
    odometry's from ``pose0`` plus ``options.estimate_error``), with the wheels'
    ``J_pinv``, the low-level ``period`` [s] and the delay in periods.

    Attributes
    ----------
    per_tick : bool
        The plant must call :meth:`tick` every low-level period (delay or odometry), else
        :meth:`end_step` after each guidance step.
    odometry, camera : bool
        The feedback dead-reckons from the wheels; it also takes camera fixes.
    estimate : (x, y, phi)
        The odometry's estimate (corrected by the fixes).
    dead_reckoning : (x, y, phi)
        With the camera, the uncorrected dead reckoning the fixes are propagated with.
    """

    def __init__(self, options: SensorOptions, pose0: Pose, J_pinv: Array, period: float,
                 delay_ticks: int) -> None:
        self.options = options
        self.sig_r, self.sig_phi = options.pose_noise
        self.rng = np.random.default_rng(options.seed)
        self.odometry = options.feedback != "truth"
        if self.odometry:
            dx, dy, dphi = options.estimate_error
            pose0 = (pose0[0] + dx, pose0[1] + dy, pose0[2] + dphi)
        self.history: deque[Pose] = deque([pose0] * (delay_ticks + 1), maxlen=delay_ticks + 1)
        self.camera = options.feedback == "odometry+camera"
        self.per_tick = bool(delay_ticks) or self.odometry
        self.Ts = period
        self._Jp = [[float(v) for v in row] for row in J_pinv]
        self.estimate: Pose = pose0
        self.dead_reckoning: Pose = pose0
        self._tick = 0
        if self.camera:
            o = options
            self._cam_rng = np.random.default_rng(np.random.SeedSequence(o.seed).spawn(1)[0])
            self._cam_delay = round(o.camera_delay / period)
            self._cam_next = 0.0  # time of the next fix [s]
            self._cam_queue: deque[tuple[int, Pose, Pose]] = deque()
            self.fixes = 0

    def _dead_reckon(self, wheel_increment: Any) -> None:
        Ts = self.Ts
        (a, b, c) = self._Jp
        dq = wheel_increment
        vx = sum(a[h] * dq[h] for h in range(len(dq))) / Ts
        vy = sum(b[h] * dq[h] for h in range(len(dq))) / Ts
        w = sum(c[h] * dq[h] for h in range(len(dq))) / Ts
        e = self.estimate
        self.estimate = integrate_pose(e[0], e[1], e[2], vx, vy, w, Ts)
        if self.camera:  # without fixes the estimate is the dead reckoning itself
            d = self.dead_reckoning
            self.dead_reckoning = integrate_pose(d[0], d[1], d[2], vx, vy, w, Ts)

    def _camera(self, true_pose: Pose) -> None:
        o = self.options
        k = self._tick
        t = k * self.Ts
        if t + 1e-12 >= self._cam_next:
            self._cam_next += 1.0 / o.camera_rate
            sr, sp = o.camera_noise
            fix = true_pose
            if sr or sp:
                e = self._cam_rng.standard_normal(3)
                fix = (fix[0] + sr * e[0], fix[1] + sr * e[1], fix[2] + sp * e[2])
            self._cam_queue.append((k + self._cam_delay, fix, self.dead_reckoning))
        while self._cam_queue and self._cam_queue[0][0] <= k:
            _, fix, odo_then = self._cam_queue.popleft()
            target = compose(fix, relative(odo_then, self.dead_reckoning))
            g = o.camera_gain
            est = self.estimate
            self.estimate = (est[0] + g * (target[0] - est[0]),
                             est[1] + g * (target[1] - est[1]),
                             est[2] + g * wrap_angle(target[2] - est[2]))
            self.fixes += 1

    def tick(self, true_pose: Pose, wheel_increment: Any) -> None:
        """One low-level period has passed: the true pose now, the wheel-angle increments
        [rad] (only when :attr:`per_tick`)."""
        self._tick += 1
        if self.odometry:
            self._dead_reckon(wheel_increment)
            if self.camera:
                self._camera(true_pose)
            self.history.append(self.estimate)
        else:
            self.history.append(true_pose)

    def end_step(self, true_pose: Pose) -> None:
        """One guidance step has passed (only needed when not :attr:`per_tick`)."""
        if not self.per_tick:
            self.history.append(true_pose)

    def measure(self) -> Pose:
        """The pose the guidance sees now."""
        mx, my, mphi = self.history[0]
        if self.sig_r or self.sig_phi:
            e = self.rng.standard_normal(3)
            mx += self.sig_r * e[0]
            my += self.sig_r * e[1]
            mphi += self.sig_phi * e[2]
        return (mx, my, mphi)
