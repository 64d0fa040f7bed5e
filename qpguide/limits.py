"""Wheel limits shared by every law that enforces them: speed, acceleration, command history.

The closed-form laws enforce the wheel-speed limit through the saturation
law; the QP and the MPC take the limits below as constraints on the wheel
speeds ``qdot = J xi``. The acceleration limit is one implementation for
every law that takes ``a_max``:

- :func:`acceleration_limit` validates the option (one value, or one per
  wheel, finite and > 0 [rad/s^2]);
- :meth:`WheelAccelerationLimit.box` is the per-step box
  ``qdot_prev -+ a_max dt`` for the time ``dt`` that elapsed since the
  previous command;
- :meth:`WheelAccelerationLimit.limit_change` moves from the previous command
  towards a new one as far as that box allows;
- :class:`CommandHistory` remembers the previous command and when it was
  issued, so that ``dt`` is always the real period of the loop that calls
  the law (the first command of a run uses the period the simulator
  announces with :meth:`~qpguide.guidance.base.GuidanceLaw.start_run`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide import validate
from qpguide.errors import InvalidInputError, OptionError

__all__ = ["WheelSpeedLimit", "WheelAccelerationLimit", "CommandHistory",
           "acceleration_limit", "project_to_bound"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class WheelSpeedLimit:
    """``|J xi|_j <= qdot_max_j`` for every wheel.

    Attributes
    ----------
    qdot_max : (N,) array
        Wheel speed limits [rad/s].
    """

    qdot_max: Array

    def box(self) -> tuple[Array, Array]:
        """``l <= J xi <= u`` form (OSQP): ``(-qdot_max, qdot_max)``."""
        return -self.qdot_max, self.qdot_max


@dataclass(frozen=True)
class WheelAccelerationLimit:
    """``|qdot - qdot_prev|_j <= a_max_j dt`` with ``dt`` the time since the previous command.

    Attributes
    ----------
    a_max : (N,) array
        Wheel acceleration limits [rad/s^2].
    """

    a_max: Array

    def box(self, qdot_prev: ArrayLike, elapsed: float) -> tuple[Array, Array]:
        """``qdot_prev -+ a_max elapsed`` [rad/s]: where the next command may go."""
        q = np.asarray(qdot_prev, dtype=float)
        d = self.a_max * elapsed
        return q - d, q + d

    def limit_change(self, qdot: Array, qdot_prev: Array, elapsed: float,
                     qdot_max: Array) -> Array:
        """Move from ``qdot_prev`` towards ``qdot`` as far as the box allows.

        The change is scaled uniformly (so a change in ``range(J)`` stays in
        it, and a convex combination of two commands within the speed bound
        stays within it); the result is clipped by one ulp onto both boxes,
        which the division can miss.

        Parameters
        ----------
        qdot, qdot_prev : (N,) arrays
            New and previous command [rad/s].
        elapsed : float
            Time since the previous command [s].
        qdot_max : (N,) array
            Wheel speed limits [rad/s].
        """
        dq = qdot - qdot_prev
        room = self.a_max * elapsed
        excess = float(np.max(np.abs(dq) / room))
        if excess <= 1.0:
            return qdot
        out = qdot_prev + dq / excess
        lo, hi = self.box(qdot_prev, elapsed)
        return np.clip(out, np.maximum(lo, -qdot_max), np.minimum(hi, qdot_max))


def acceleration_limit(a_max: float | ArrayLike | None, n: int
                       ) -> WheelAccelerationLimit | None:
    """Validate the ``a_max`` option: ``None``, one value, or one per wheel [rad/s^2].

    Raises
    ------
    OptionError
        Not finite and > 0, or not ``n`` values.
    """
    if a_max is None:
        return None
    if isinstance(a_max, str):
        raise OptionError(f"a_max: must be a number or {n} numbers [rad/s^2], got {a_max!r}")
    return WheelAccelerationLimit(validate.per_wheel("a_max", a_max, n, unit="rad/s^2",
                                                     lo=0.0, lo_open=True))


class CommandHistory:
    """The previous command of a law and the time it was issued.

    The acceleration limit of every law is taken over the time that really
    elapsed between two commands, so a law obeys ``a_max`` whatever the
    period of the loop that calls it. The first command of a run has no
    predecessor but the robot at rest (``qdot = 0``); its period is the one
    announced for the run (:meth:`reset` with ``period``).

    Parameters
    ----------
    n : int
        Number of wheels.
    """

    def __init__(self, n: int) -> None:
        self.n = n
        self.reset()

    def reset(self, period: float | None = None) -> None:
        """Start a run at rest; ``period`` [s] is the time allowed for the first command."""
        self.qdot_prev: Array = np.zeros(self.n)
        self.t_prev: float | None = None
        self.first_period = period

    def elapsed(self, t: float, who: str) -> float:
        """Time since the previous command [s] (the run's period at the first command).

        Raises
        ------
        OptionError
            First command of a run whose period was not announced.
        InvalidInputError
            ``t`` does not come after the previous command.
        """
        if self.t_prev is None:
            if self.first_period is None:
                raise OptionError(
                    f"{who}: a_max needs the period of the first command of a run: call "
                    "reset() through start_run(period=dt) before the first command "
                    "(qpguide.simulate does)")
            return self.first_period
        dt = t - self.t_prev
        if not dt > 0 or not math.isfinite(dt):
            raise InvalidInputError(
                f"{who}: command at t = {t} s does not come after the previous one at "
                f"t = {self.t_prev} s; the acceleration limit needs increasing times "
                "(call start_run() to begin a new run)")
        return dt

    def remember(self, qdot: Array, t: float) -> None:
        """Record the command just issued at time ``t`` [s]."""
        self.qdot_prev = qdot
        self.t_prev = t


def project_to_bound(qdot: Array, qdot_max: Array) -> Array:
    """Scale ``qdot`` uniformly so that ``|qdot_j| <= qdot_max_j`` holds exactly.

    Used on solver outputs, which meet the bound only to solver tolerance.
    Scaling (rather than clipping) keeps ``qdot`` in ``range(J)``.
    """
    if np.all(np.abs(qdot) <= qdot_max):
        return qdot
    load = float(np.max(np.abs(qdot) / qdot_max))
    out = qdot / load if load > 1.0 else qdot
    # The ratio and the division can each round one ulp the wrong way; clip that ulp away.
    return np.clip(out, -qdot_max, qdot_max)
