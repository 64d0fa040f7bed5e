"""Wheel limits shared by every law that enforces them: speed, acceleration, command history.

The closed-form laws enforce the speed limit through their weights; the QP and the
MPC take these limits as constraints on ``qdot = J xi``. The acceleration limit
``|qdot - qdot_prev| <= a_max dt`` (:func:`acceleration_limit`) is taken over the
time that really elapsed since the previous command (:class:`CommandHistory`).

Traction (:class:`TractionModel`, ``docs/method.md`` section 6): each wheel's
ground force and normal load, linear in the wheel accelerations, assuming rolling
without slip on a rigid chassis and leaving out the Coriolis and centripetal
forces ``m w v`` (0.04 m/s^2 on the paper's circle against ``mu g`` = 5.9 m/s^2;
up to 0.87 m/s^2 at the Volksbot's top speeds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide import validate
from qpguide.errors import InvalidInputError, NonFiniteInputError, OptionError
from qpguide.robot.dynamics import dynamic_model, normal_load_change
from qpguide.robot.model import Robot

__all__ = ["WheelSpeedLimit", "WheelAccelerationLimit", "CommandHistory", "TractionModel",
           "traction_model", "traction_acceleration_limit", "acceleration_limit",
           "project_to_bound", "limit_command", "solver_bounds", "TRACTION", "SOLVER_INFINITY"]

TRACTION = "traction"
"""``a_max="traction"``: the bounds of :func:`traction_acceleration_limit`."""

SOLVER_INFINITY = 1e30
"""What a solver is given for an unbounded side of a constraint row (OSQP's ``OSQP_INFTY``)."""

Array = NDArray[np.float64]


@dataclass(frozen=True)
class WheelSpeedLimit:
    """``|J xi|_j <= qdot_max_j`` for every wheel (``qdot_max`` (N,) [rad/s])."""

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
    option : str, optional
        The named option the limits were built from (``"traction"``), else ``None``.
    """

    a_max: Array
    option: str | None = None

    def describe(self) -> str | list[float]:
        """The ``a_max`` option that rebuilds this limit: its name, or one value per wheel."""
        return self.option if self.option is not None else self.a_max.tolist()

    def box(self, qdot_prev: ArrayLike, elapsed: float) -> tuple[Array, Array]:
        """``qdot_prev -+ a_max elapsed`` [rad/s]: where the next command may go."""
        q = np.asarray(qdot_prev, dtype=float)
        d = self.a_max * elapsed
        return q - d, q + d

    def limit_change(self, qdot: Array, qdot_prev: Array, elapsed: float,
                     qdot_max: Array) -> Array:
        """Move from ``qdot_prev`` towards ``qdot`` [rad/s] as far as the box of ``elapsed``
        [s] allows, within ``qdot_max``: the change is scaled uniformly (it stays in
        ``range(J)``), then clipped onto both boxes (the ulp the division can miss)."""
        dq = qdot - qdot_prev
        room = self.a_max * elapsed
        excess = float(np.max(np.abs(dq) / room))
        if excess <= 1.0:
            return qdot
        out = qdot_prev + dq / excess
        lo, hi = self.box(qdot_prev, elapsed)
        return np.clip(out, np.maximum(lo, -qdot_max), np.minimum(hi, qdot_max))


def acceleration_limit(a_max: float | ArrayLike | str | None, robot: Robot
                       ) -> WheelAccelerationLimit | None:
    """Validate the ``a_max`` option: ``None``, one value, one per wheel [rad/s^2], or
    ``"traction"`` (:func:`traction_acceleration_limit` of ``robot``).

    Raises
    ------
    OptionError
        Not finite and > 0, not one value per wheel, or another string.
    ModelError
        ``"traction"`` for a robot without ``[dynamics]``.
    """
    n = robot.n_wheels
    if a_max is None:
        return None
    if isinstance(a_max, str):
        if a_max != TRACTION:
            raise OptionError(f"a_max: must be a number, {n} numbers [rad/s^2] or "
                              f"'{TRACTION}', got {a_max!r}")
        return WheelAccelerationLimit(traction_acceleration_limit(robot), option=TRACTION)
    return WheelAccelerationLimit(validate.per_wheel("a_max", a_max, n, unit="rad/s^2",
                                                     lo=0.0, lo_open=True))


@dataclass(frozen=True, eq=False)
class TractionModel:
    """Ground forces and normal loads as linear functions of the wheel accelerations.

    For ``qdd`` in ``range(J)`` the ground torques are ``v = A qdd`` with
    ``A = J+' Mb J+`` (least-norm for N > 3), wheel ``h`` pushes with
    ``|v_h| / (rho_h |cos gamma_h|)`` along its roller axis, and its normal
    load is ``N0_h + (L qdd)_h`` (:func:`qpguide.robot.dynamics.dynamic_model`).

    Attributes
    ----------
    A : (N, N) array
        Ground torque per wheel acceleration [N m / (rad/s^2)].
    force_per_torque : (N,) array
        ``1 / (rho_h |cos gamma_h|)`` [1/m].
    static_load : (N,) array
        ``N0`` [N].
    load_transfer : (N, N) array
        ``L`` [N / (rad/s^2)].
    mu : float
    """

    A: Array
    force_per_torque: Array
    static_load: Array
    load_transfer: Array
    mu: float
    _rows: tuple[Array, Array] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        F = self.force_per_torque[:, None] * self.A
        muL = self.mu * self.load_transfer
        G = np.vstack([F - muL, -F - muL])
        h = np.concatenate([self.mu * self.static_load, self.mu * self.static_load])
        G.setflags(write=False)
        h.setflags(write=False)
        object.__setattr__(self, "_rows", (G, h))

    def rows(self) -> tuple[Array, Array]:
        """``G qdd <= h``: ``(f_h A_h -+ mu L_h) qdd <= mu N0_h``, two rows per wheel
        (read-only)."""
        return self._rows

    def twist_rows(self, J: Array) -> tuple[Array, Array]:
        """The traction rows on the body twist: ``G J / ||G J||`` (``2N x 3``, unit rows)
        and the norms ``||G J||``, so that the rows of :meth:`rows` on the change
        ``J xi - qdot_prev`` read ``rows xi <=`` :meth:`change_bounds`."""
        G, _ = self._rows
        GJ = G @ J
        norm = np.linalg.norm(GJ, axis=1)
        return GJ / norm[:, None], norm

    def change_bounds(self, qdot_prev: Array, elapsed: float, norm: Array) -> Array:
        """Right-hand sides ``(h elapsed + G qdot_prev) / norm`` of the rows of
        :meth:`twist_rows` for a step of ``elapsed`` [s]."""
        G, h = self._rows
        return (h * elapsed + G @ qdot_prev) / norm

    def limit_change(self, qdot: Array, qdot_prev: Array, elapsed: float) -> Array:
        """Move from ``qdot_prev`` towards ``qdot`` as far as every wheel's traction allows
        over ``elapsed`` [s] (a uniformly shorter change keeps the rows)."""
        G, h = self._rows
        lhs = G @ (qdot - qdot_prev)
        excess = float(np.max(lhs / (h * elapsed)))
        if excess <= 1.0:
            return qdot
        return qdot_prev + (qdot - qdot_prev) / excess

    def worst_ratio(self, qdd_bound: Array) -> Array:
        """Largest force over ``mu N_h`` of each wheel for any ``|qdd_k| <= qdd_bound_k``
        (exact: the rows' absolute values times the bounds)."""
        G, h = self._rows
        worst = np.abs(G) @ qdd_bound
        n = self.A.shape[0]
        return np.maximum(worst[:n] / h[:n], worst[n:] / h[n:])


def traction_model(robot: Robot, mu: float | None = None) -> TractionModel:
    """The :class:`TractionModel` of ``robot`` (``mu`` default: ``dynamics.mu``;
    :class:`~qpguide.errors.ModelError` without a ``[dynamics]`` section)."""
    model = dynamic_model(robot, motor_model="quasi_static")
    p = model.params
    mu_ = p.mu if mu is None else validate.positive("mu", mu, "-")
    Jp = model.J_pinv
    A = Jp.T @ model.Mb @ Jp
    L = normal_load_change(A, model)  # load change per unit of each column of A
    return TractionModel(A=A, force_per_torque=np.array(model.force_per_torque),
                         static_load=np.array(model.load_static), load_transfer=L, mu=mu_)


def traction_acceleration_limit(robot: Robot, mu: float | None = None) -> Array:
    """Per-wheel acceleration bounds ``a_k = qdot_max_k / T`` [rad/s^2], ``T`` the shortest
    spin-up time for which any ``|qdd_k| <= a_k`` keeps every wheel within ``mu N_h``
    (``robot`` with ``[dynamics]``; ``mu`` default ``dynamics.mu``)."""
    tm = traction_model(robot, mu)
    ratio = tm.worst_ratio(np.asarray(robot.qdot_max, dtype=float))
    scale = float(np.max(ratio))
    return np.asarray(robot.qdot_max, dtype=float) / scale


class CommandHistory:
    """The previous command of a law (``n`` wheels) and its time, so that ``a_max`` holds
    whatever the loop's period; a run starts at rest."""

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
    """Scale ``qdot`` uniformly (it stays in ``range(J)``) so that ``|qdot_j| <=
    qdot_max_j`` holds exactly, not only to a solver's tolerance.

    Raises
    ------
    NonFiniteInputError
        ``qdot`` holds NaN or infinity (no scaling holds it within the bound).
    """
    if np.all(np.abs(qdot) <= qdot_max):
        return qdot
    load = float(np.max(np.abs(qdot) / qdot_max))
    if not math.isfinite(load):
        raise NonFiniteInputError(f"project_to_bound: the command is not finite: {qdot.tolist()}")
    out = qdot / load if load > 1.0 else qdot
    # The ratio and the division can each round one ulp the wrong way; clip that ulp away.
    return np.clip(out, -qdot_max, qdot_max)


def limit_command(qdot: Array, qdot_max: Array, qdot_prev: Array, elapsed: float,
                  accel: WheelAccelerationLimit | None = None,
                  traction: TractionModel | None = None) -> Array:
    """The limits applied to a solver's command [rad/s], in order: :func:`project_to_bound`,
    :meth:`WheelAccelerationLimit.limit_change`, :meth:`TractionModel.limit_change`
    (``elapsed`` [s] since ``qdot_prev``); ``qdot`` itself when no limit changed it."""
    out = project_to_bound(qdot, qdot_max)
    if accel is not None:
        out = accel.limit_change(out, qdot_prev, elapsed, qdot_max)
    if traction is not None:
        out = traction.limit_change(out, qdot_prev, elapsed)
    return out


def solver_bounds(lo: Array, hi: Array) -> tuple[Array, Array]:
    """``lo``, ``hi`` with infinite entries replaced by ``-+SOLVER_INFINITY``."""
    return (np.maximum(lo, -SOLVER_INFINITY), np.minimum(hi, SOLVER_INFINITY))
