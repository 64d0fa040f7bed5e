"""The MPC problem shared by both variants: horizon, reference preview, cost, limits.

Decision vector ``z = [x_1, ..., x_H, u_0, ..., u_{H-1}]`` (poses after each
step, then the body twists held over each step); the dynamics (the exact step of
:mod:`~qpguide.guidance.mpc.discretisation`) are the only nonlinearity; the cost
of each group ``"position"``, ``"heading"``, ``"rate"`` is ``J_g = |S_g z + U_g
p|^2``, the same for both variants, ``p = [x_0, r_d,0..H, phi_d,0..H, u_prev]``.

Task costs. For a task with error ``e`` and gain ``K`` (``Kr`` of eq. (23),
``Kphi`` of eq. (24))::

    J = sum_{k=0}^{H-1} h_k ( |K e_k|^2 + |(e_{k+1} - e_k) / h_k|^2 ) + e_H' K e_H

the discretised ``int |K e|^2 + |edot|^2 dt``, whose unconstrained optimum for
``edot = desired velocity - velocity`` is the task's feedback law ``edot = -K
e`` with cost-to-go ``e' K e = 2 V`` (the Lyapunov function: the terminal
term). Without saturation and at long horizons the MPC reproduces eqs.
(23)-(24); when the wheels saturate it redistributes the effort over the
horizon and between the tasks by the priority. Input-rate regularisation:
``rate_weight sum_k |D (u_k - u_{k-1})|^2``, ``D = diag(1 / qdot_max) J``,
``u_{-1}`` the twist of the last command.

Time grid: ``h_0 = period`` (the command ``u_0`` is held exactly that long),
then ``h_k = step``; with a uniform ``step > period`` a curved reference would
be tracked with a bias of about ``|rddot_d| step / (2 K)``.

Constraints every step (:mod:`qpguide.limits`): ``|J u_k|_j <= qdot_max_j``;
with ``a_max``, ``|J (u_k - u_{k-1})|_j <= a_max_j dt_k`` (``dt_0`` the measured
time since the last command, ``dt_k = h_{k-1}`` after); with ``traction``, two
rows per wheel and step (:class:`~qpguide.limits.TractionModel`); the decoupled rows
of :meth:`MPCProblem.decoupled_rows` (``docs/method.md`` section 7).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from qpguide import validate
from qpguide.errors import NonFiniteInputError
from qpguide.guidance.base import PRIORITIES
from qpguide.guidance.mpc.discretisation import twist_between
from qpguide.limits import SOLVER_INFINITY, TractionModel, WheelAccelerationLimit, WheelSpeedLimit
from qpguide.references import (
    Circle,
    ConstantHeading,
    ConstantPoint,
    HeadingRate,
    Lemniscate,
    PathHeadingReference,
    Reference,
    StraightLine,
)
from qpguide.robot.model import Robot
from qpguide.tasks import HeadingTask, PositionTask, wrap_angle, wrap_angles

__all__ = ["MPCProblem", "Preview", "GROUPS", "LEXICOGRAPHIC_ATOL", "STAGE1_REGULARISATION",
           "DecoupledRows"]

Array = NDArray[np.float64]
PreviewPlan = Callable[[Array, Array, float, Array, Array, Array], tuple[Array, Array, bool]]
"""``(r_d, phi_d, phi_0, h, rdot_d, phidot_d) -> (phi, twists, finite)``."""

GROUPS = ("position", "heading", "rate")
"""Residual groups of the cost."""

LEXICOGRAPHIC_ATOL = 1e-9
"""Absolute slack added to the high-priority bound of the lexicographic mode [cost units]."""

STAGE1_REGULARISATION = 1e-6
"""Weight of the low-priority and rate costs in stage 1 of the lexicographic mode (both
backends): makes the stage-1 optimum unique."""


@dataclass(frozen=True)
class Preview:
    """The reference at the grid times ``t_k`` (``t_0 = t``, ``k = 0..H``): ``r_d``, ``rdot_d``
    (H+1, 2), ``phi_d`` (unwrapped within ``pi`` of the robot's heading at ``k = 0``,
    continuous along the horizon), ``phidot_d`` (H+1,), and the feed-forward plan ``twist``
    (H, 3): the body twists that move the reference pose from ``t_k`` to ``t_{k+1}``."""

    r: Array
    phi: Array
    twist: Array
    rdot: Array
    phidot: Array


@dataclass(frozen=True)
class DecoupledRows:
    """The decoupled rows of one step (:meth:`MPCProblem.decoupled_rows`): row ``i`` of stage
    ``k`` is ``coefficients[i] . u_k`` within ``lo[i], hi[i]``; ``own`` (H, 3): each stage's
    ``(vbar_k, wbar_k)`` at the nominal poses (``vbar_k = 0`` under position priority)."""

    coefficients: Array
    lo: Array
    hi: Array
    own: Array


@dataclass(frozen=True, eq=False)
class MPCProblem:
    """Horizon, cost and limits of the MPC, built once per controller (module docstring).

    ``horizon`` ``H`` steps of ``step`` [s] after the first, ``period`` [s];
    ``priority_weight``: the high-priority cost's weight in the weighted mode (the
    low one's is 1); ``accel_limit``, ``traction``: the rate limits of every step;
    ``decoupled``: the decoupled rows after the other limits.
    """

    robot: Robot
    horizon: int
    step: float
    period: float
    position_task: PositionTask
    heading_task: HeadingTask
    priority: str
    priority_weight: float = 1000.0
    rate_weight: float = 1e-3
    accel_limit: WheelAccelerationLimit | None = None
    traction: TractionModel | None = None
    decoupled: bool = False

    intervals: Array = field(init=False, repr=False)
    """``h_0..h_{H-1}`` [s]."""
    offsets: Array = field(init=False, repr=False)
    """``t_k - t`` for ``k = 0..H`` [s]."""
    S: dict[str, sp.csc_matrix] = field(init=False, repr=False)
    U: dict[str, sp.csc_matrix] = field(init=False, repr=False)
    C: sp.csc_matrix = field(init=False, repr=False)
    _traction_twist: tuple[Array, Array] | None = field(init=False, repr=False)
    """``TractionModel.twist_rows(J)``: the unit traction rows and their norms."""
    _bounds_fixed: tuple[Array, Array] = field(init=False, repr=False)
    """The bounds of :meth:`bounds` but for the rows of ``u_0``'s change."""

    def __post_init__(self) -> None:
        validate.choice("priority", self.priority, PRIORITIES)
        h = np.full(self.horizon, float(self.step))
        h[0] = self.period
        object.__setattr__(self, "intervals", h)
        object.__setattr__(self, "offsets", np.concatenate([[0.0], np.cumsum(h)]))
        S, U = self._residuals()
        object.__setattr__(self, "S", {g: sp.csc_matrix(S[g]) for g in GROUPS})
        object.__setattr__(self, "U", {g: sp.csc_matrix(U[g]) for g in GROUPS})
        object.__setattr__(self, "_traction_twist", None if self.traction is None
                           else self.traction.twist_rows(self.robot.J))
        object.__setattr__(self, "C", sp.csc_matrix(self._constraint_matrix()))
        object.__setattr__(self, "_bounds_fixed", self._fixed_bounds())

    @property
    def n_z(self) -> int:
        """Number of decision variables, ``6 H``."""
        return 6 * self.horizon

    @property
    def n_p(self) -> int:
        """Number of parameters, ``3 + 3 (H + 1) + 3``."""
        return 3 * self.horizon + 9

    @property
    def high(self) -> str:
        """Residual group of the high-priority task."""
        return self.priority

    @property
    def low(self) -> str:
        """Residual group of the low-priority task."""
        return "heading" if self.priority == "position" else "position"

    def x_index(self, k: int) -> int:
        """Offset of ``x_k`` (``k = 1..H``) in ``z``."""
        return 3 * (k - 1)

    def u_index(self, k: int) -> int:
        """Offset of ``u_k`` (``k = 0..H-1``) in ``z``."""
        return 3 * self.horizon + 3 * k

    def split(self, z: Array) -> tuple[Array, Array]:
        """``(poses x_1..x_H (H, 3), twists u_0..u_{H-1} (H, 3))`` of ``z``."""
        H = self.horizon
        return z[:3 * H].reshape(H, 3), z[3 * H:].reshape(H, 3)

    def join(self, poses: Array, twists: Array) -> Array:
        """Inverse of :meth:`split`."""
        return np.concatenate([poses.ravel(), twists.ravel()])

    def preview(self, t: float, pose: tuple[float, float, float], reference: Reference,
                plan: PreviewPlan | None = None) -> Preview:
        """Sample ``reference`` at the grid times ``t_k`` and build the feed-forward plan.

        The library's own types are sampled vectorised (:func:`_sample_vectorised`;
        time by time if the reference gives otherwise at ``t``), any other
        reference once per grid time; ``plan``: the compiled unwrapping and
        feed-forward plan (:func:`~.ltv.compiled.preview_plan`), or None. Raises
        :class:`~qpguide.errors.NonFiniteInputError` for a non-finite sample.
        """
        h = self.intervals
        times = t + self.offsets
        sampled = _sample_vectorised(reference, times)
        if sampled is None:
            r, phi, rdot, phidot = self._sample_each(times, pose, reference)
        else:
            r, rdot, phid, phidot = sampled
            # The reference is still called at t (a recording wrapper keeps that sample), and
            # must give what the formulas gave there; else it is sampled time by time.
            s0 = reference(float(times[0]))
            if not (s0.r[0] == r[0, 0] and s0.r[1] == r[0, 1] and s0.rdot[0] == rdot[0, 0]
                    and s0.rdot[1] == rdot[0, 1] and s0.phi == phid[0]
                    and s0.phidot == phidot[0]):
                r, phi, rdot, phidot = self._sample_each(times, pose, reference)
                sampled = None
        if sampled is not None:
            # The heading error of eq. (24), wrapped: the MPC steers the short way; then the
            # wrapped increments, summed in the order of the per-sample loop.
            phi0 = pose[2] + wrap_angle(float(phid[0]) - pose[2])
            if plan is not None:
                phi, twist, finite = plan(r, phid, phi0, h, rdot, phidot)
                if finite:
                    return Preview(r, phi, twist, rdot, phidot)
                # (not finite: the checks below say where)
            phi = np.empty(times.size)
            phi[0] = phi0
            phi[1:] = wrap_angles(phid[1:] - phid[:-1])
            np.add.accumulate(phi, out=phi)
        if not (np.isfinite(r).all() and np.isfinite(phi).all() and np.isfinite(rdot).all()
                and np.isfinite(phidot).all()):
            raise NonFiniteInputError(f"non-finite reference sample on the horizon from t = {t}; "
                                      "check the reference")
        poses = np.empty((times.size, 3))
        poses[:, :2] = r
        poses[:, 2] = phi
        return Preview(r, phi, twist_between(poses, h), rdot, phidot)

    def _sample_each(self, times: Array, pose: tuple[float, float, float],
                     reference: Reference) -> tuple[Array, Array, Array, Array]:
        """``r, phi, rdot, phidot`` on the grid, one call of ``reference`` per time."""
        n = times.size
        r = np.empty((n, 2))
        phi = np.empty(n)
        rdot = np.empty((n, 2))
        phidot = np.empty(n)
        prev = 0.0
        for k in range(n):
            s = reference(float(times[k]))
            r[k] = s.r
            rdot[k] = s.rdot
            phidot[k] = s.phidot
            if k == 0:
                # The heading error of eq. (24), wrapped: the MPC steers the short way.
                phi[0] = pose[2] + wrap_angle(s.phi - pose[2])
            else:
                phi[k] = phi[k - 1] + wrap_angle(s.phi - prev)
            prev = s.phi
        return r, phi, rdot, phidot

    def parameters(self, pose: tuple[float, float, float], preview: Preview,
                   u_prev: Array) -> Array:
        """The parameter vector ``p = [x_0, r_d (row-major), phi_d, u_prev]``."""
        return np.concatenate([np.asarray(pose, dtype=float), preview.r.ravel(), preview.phi,
                               u_prev])

    def _residuals(self) -> tuple[dict[str, Array], dict[str, Array]]:
        H = self.horizon
        n_z, n_p = self.n_z, self.n_p
        sqrt_h = np.sqrt(self.intervals)
        Kr = np.array(self.position_task.matrix)
        # Terminal weight: the symmetric square root of the Hessian of 2 V1 = e_r' Kr e_r (Kr).
        ev, V = np.linalg.eigh(Kr)
        L_term = V @ np.diag(np.sqrt(ev)) @ V.T
        kphi = self.heading_task.kphi
        l_phi = math.sqrt(kphi)

        def task(gain: Array, terminal: Array, ref_col: Callable[[int], int], pose_col: int
                 ) -> tuple[Array, Array]:
            """``S, U`` of a task's residuals, its error ``e_k = ref_k - pose_k[pose_col:]``."""
            d = gain.shape[0]

            def rows(k: int, G: Array) -> tuple[Array, Array]:
                """Rows ``G e_k`` split into their z and p parts."""
                s = np.zeros((d, n_z))
                u = np.zeros((d, n_p))
                u[:, ref_col(k):ref_col(k) + d] += G
                if k == 0:
                    u[:, pose_col:pose_col + d] -= G
                else:
                    s[:, self.x_index(k) + pose_col:self.x_index(k) + pose_col + d] -= G
                return s, u

            blocks = []
            for k in range(H):
                sh = sqrt_h[k]
                blocks.append(rows(k, sh * gain))
                (b_s, b_u), (c_s, c_u) = rows(k + 1, np.eye(d) / sh), rows(k, np.eye(d) / sh)
                blocks.append((b_s - c_s, b_u - c_u))
            blocks.append(rows(H, terminal))
            return np.vstack([b[0] for b in blocks]), np.vstack([b[1] for b in blocks])

        S: dict[str, Array] = {}
        U: dict[str, Array] = {}
        # r_d,k and phi_d,k in p; r_0, phi_0 (x_0) are parameters.
        S["position"], U["position"] = task(Kr, L_term, lambda k: 3 + 2 * k, 0)
        S["heading"], U["heading"] = task(np.array([[kphi]]), np.array([[l_phi]]),
                                          lambda k: 3 + 2 * (H + 1) + k, 2)

        D = math.sqrt(self.rate_weight) * self.robot.J / self.robot.qdot_max[:, None]
        u_rate = np.zeros((self.robot.n_wheels * H, n_p))
        up_col = 3 + 3 * (H + 1)  # u_prev in p
        u_rate[:D.shape[0], up_col:up_col + 3] = -D
        s_rate = self._change_rows(D)
        S["rate"], U["rate"] = s_rate, u_rate
        return S, U

    def hessian(self, weights: dict[str, float]) -> Array:
        """Dense ``2 sum_g w_g S_g' S_g`` (the Hessian of the weighted cost in ``z``)."""
        P = np.zeros((self.n_z, self.n_z))
        for g, w in weights.items():
            if w:
                S = self.S[g]
                P += 2.0 * w * (S.T @ S).toarray()
        return P

    def gradient_map(self, weights: dict[str, float]) -> sp.csr_matrix:
        """``G`` with ``q = G p`` the gradient of the weighted cost at ``z = 0``."""
        G = sp.csr_matrix((self.n_z, self.n_p))
        for g, w in weights.items():
            if w:
                G = G + 2.0 * w * (self.S[g].T @ self.U[g])
        return sp.csr_matrix(G)

    def weighted(self) -> dict[str, float]:
        """Group weights of the weighted mode."""
        return {self.high: self.priority_weight, self.low: 1.0, "rate": 1.0}

    @property
    def n_speed_rows(self) -> int:
        return self.robot.n_wheels * self.horizon

    @property
    def decoupled_rows_per_stage(self) -> int:
        """Decoupled rows per stage: 1 (``w_k``, position priority), 3 (``v_k``, then ``w_k``,
        heading priority), 0 if off."""
        if not self.decoupled:
            return 0
        return 1 if self.priority == "position" else 3

    @property
    def decoupled_offset(self) -> int:
        """First row of the decoupled rows in :attr:`C` (they come last)."""
        return self.n_constraints - self.decoupled_rows_per_stage * self.horizon

    @property
    def n_constraints(self) -> int:
        """Rows of :attr:`C`: wheel speeds, their changes, traction, decoupled rows."""
        n = self.n_speed_rows
        return (n * (1 + (self.accel_limit is not None) + 2 * (self.traction is not None))
                + self.decoupled_rows_per_stage * self.horizon)

    def _change_rows(self, M: Array) -> Array:
        """Rows ``M (u_k - u_{k-1})`` of every stage on ``z`` (``u_{-1}`` is data)."""
        n = M.shape[0]
        out = np.zeros((n * self.horizon, self.n_z))
        for k in range(self.horizon):
            rows = slice(n * k, n * (k + 1))
            out[rows, self.u_index(k):self.u_index(k) + 3] = M
            if k > 0:
                out[rows, self.u_index(k - 1):self.u_index(k - 1) + 3] = -M
        return out

    def _constraint_matrix(self) -> Array:
        H, N = self.horizon, self.robot.n_wheels
        J = self.robot.J
        speed = np.zeros((N * H, self.n_z))
        for k in range(H):
            speed[N * k:N * (k + 1), self.u_index(k):self.u_index(k) + 3] = J
        blocks = [speed]
        if self.accel_limit is not None:
            blocks.append(self._change_rows(J))
        if self._traction_twist is not None:
            blocks.append(self._change_rows(self._traction_twist[0]))
        # Placeholders with the pattern of every step's decoupled rows (decoupled_rows gives
        # the values).
        m = self.decoupled_rows_per_stage
        dec = np.zeros((m * H, self.n_z))
        for k in range(H):
            iu = self.u_index(k)
            if m == 1:
                dec[k, iu + 2] = 1.0
            elif m == 3:
                dec[3 * k:3 * k + 2, iu:iu + 2] = 1.0
                dec[3 * k + 2, iu + 2] = 1.0
        return np.vstack(blocks + [dec])

    def _fixed_bounds(self) -> tuple[Array, Array]:
        """``lo``, ``hi`` of :meth:`bounds`, zeros for the rows of ``u_0``'s change (read-only)."""
        H = self.horizon
        lo_v, hi_v = WheelSpeedLimit(self.robot.qdot_max).box()
        lo = [np.tile(lo_v, H)]
        hi = [np.tile(hi_v, H)]
        N = self.robot.n_wheels
        if self.accel_limit is not None:
            lo.append(np.zeros(N))
            hi.append(np.zeros(N))
            zero = np.zeros(N)
            for k in range(1, H):
                lok, hik = self.accel_limit.box(zero, float(self.intervals[k - 1]))
                lo.append(lok)
                hi.append(hik)
        if self.traction is not None:
            assert self._traction_twist is not None
            _, norm = self._traction_twist
            _, h = self.traction.rows()
            lo.append(np.zeros(2 * N))
            hi.append(np.zeros(2 * N))
            for k in range(1, H):
                rhs = h * float(self.intervals[k - 1])
                lo.append(np.full(rhs.size, -SOLVER_INFINITY))
                hi.append(rhs / norm)
        n_dec = self.decoupled_rows_per_stage * H
        lo.append(np.zeros(n_dec))  # written by decoupled_rows every step
        hi.append(np.zeros(n_dec))
        out = np.concatenate(lo), np.concatenate(hi)
        for a in out:
            a.setflags(write=False)
        return out

    def bounds(self, qdot_prev: Array, period: float) -> tuple[Array, Array]:
        """``lo <= C z <= hi`` after the command ``qdot_prev`` [rad/s] of ``period`` [s] ago.

        Only the rows of ``u_0``'s change depend on the step; the decoupled rows'
        bounds are zero here (the LTV backend writes them, :meth:`decoupled_rows`).
        """
        N = self.robot.n_wheels
        lo, hi = (b.copy() for b in self._bounds_fixed)
        off = self.n_speed_rows
        if self.accel_limit is not None:
            lo[off:off + N], hi[off:off + N] = self.accel_limit.box(qdot_prev, period)
            off += self.n_speed_rows
        if self.traction is not None:
            assert self._traction_twist is not None
            lo[off:off + 2 * N] = -SOLVER_INFINITY
            hi[off:off + 2 * N] = self.traction.change_bounds(qdot_prev, period,
                                                              self._traction_twist[1])
        return lo, hi

    def decoupled_rows(self, starts: Array, preview: Preview) -> DecoupledRows:
        """The decoupled rows about the nominal poses ``starts``: ``w_k`` between 0 and
        ``wbar_k`` (eq. (24)), and under heading priority ``v_k`` along ``vbar_k`` (eq.
        (23)) between 0 and ``|vbar_k|`` and 0 across it (along ``(1, 0)`` if ``vbar_k = 0``).

        ``starts`` (K, 3): the pose at the start of each interval, ``x_0``
        (measured), then the nominal ``xbar_1..xbar_{K-1}`` [m, m, rad] (``K =
        H``; fewer give the rows of the first ``K`` stages).
        """
        H = starts.shape[0]
        phi = starts[:, 2]
        m = self.decoupled_rows_per_stage
        own = np.zeros((H, 3))
        coef = np.zeros((m * H, 3))
        lo = np.zeros(m * H)
        hi = np.zeros(m * H)
        # eq. (24) along the nominal; phi_d is unwrapped as in the heading cost, and at k = 0
        # phi_d,0 - phi_0 is the wrapped error of eq. (24). The yaw row is the last one.
        wbar = preview.phidot[:H] + self.heading_task.kphi * (preview.phi[:H] - phi)
        own[:, 2] = wbar
        coef[m - 1::m, 2] = 1.0
        lo[m - 1::m] = np.minimum(wbar, 0.0)
        hi[m - 1::m] = np.maximum(wbar, 0.0)
        if m == 1:
            return DecoupledRows(coef, lo, hi, own)
        # eq. (23) along the nominal, in the body frame.
        k11, k12, k22 = self.position_task.kr
        e = preview.r[:H] - starts[:, :2]
        vin = preview.rdot[:H] + np.column_stack([k11 * e[:, 0] + k12 * e[:, 1],
                                                  k12 * e[:, 0] + k22 * e[:, 1]])
        c, s = np.cos(phi), np.sin(phi)
        vb = np.column_stack([c * vin[:, 0] + s * vin[:, 1], -s * vin[:, 0] + c * vin[:, 1]])
        norm = np.hypot(vb[:, 0], vb[:, 1])
        zero = norm == 0.0
        unit = np.where(zero[:, None], np.array([1.0, 0.0]),
                        vb / np.where(zero, 1.0, norm)[:, None])
        own[:, :2] = vb
        coef[0::m, 0:2] = unit  # along vbar: 0 <= e . v <= |vbar|
        coef[1::m, 0] = -unit[:, 1]  # across: n . v = 0
        coef[1::m, 1] = unit[:, 0]
        hi[0::m] = norm
        return DecoupledRows(coef, lo, hi, own)

    def decouple(self, twist: Array, own: Array) -> Array:
        """``twist`` with its confined parts projected onto ``s own``, ``s`` in ``[0, 1]``: applied
        to the command (``own`` at the measured pose), it removes the solver's tolerance."""
        out = np.array(twist, dtype=float)
        out[2] = min(max(out[2], min(own[2], 0.0)), max(own[2], 0.0))
        if self.priority == "position":
            return out
        v = own[:2]
        n2 = float(v @ v)
        s = 0.0 if n2 == 0.0 else min(max(float(out[:2] @ v) / n2, 0.0), 1.0)
        out[:2] = s * v
        return out


def _sample_vectorised(reference: Reference, times: Array
                       ) -> tuple[Array, Array, Array, Array] | None:
    """``r_d, rdot_d`` (n, 2), ``phi_d, phidot_d`` (n,) at ``times`` by the formulas of the
    library's own path and heading types (exactly those: a subclass may override a method),
    for a :class:`~qpguide.references.PathHeadingReference` or a wrapper that names one as
    its ``wrapped``; None for any other reference."""
    base: object = reference
    for _ in range(8):  # a wrapper that names what it wraps, as the simulator's recorder
        if type(base) is PathHeadingReference:
            break
        base = getattr(base, "wrapped", None)
    if type(base) is not PathHeadingReference:
        return None
    path, heading = base.path, base.heading
    n = times.size
    r = np.empty((n, 2))
    rdot = np.empty((n, 2))
    if type(path) is Circle:
        a = path.phase + path.speed / path.radius * times
        ca, sa = np.cos(a), np.sin(a)
        r[:, 0] = path.center[0] + path.radius * ca
        r[:, 1] = path.center[1] + path.radius * sa
        rdot[:, 0] = -path.speed * sa
        rdot[:, 1] = path.speed * ca
    elif type(path) is StraightLine:
        r[:, 0] = path.start[0] + times * path.vel[0]
        r[:, 1] = path.start[1] + times * path.vel[1]
        rdot[:] = path.vel
    elif type(path) is ConstantPoint:
        r[:] = path.point
        rdot[:] = 0.0
    elif type(path) is Lemniscate:
        f = path.frequency
        th = f * times
        sn, cs = np.sin(th), np.cos(th)
        r[:, 0] = path.center[0] + path.size * sn
        r[:, 1] = path.center[1] + path.size * sn * cs
        rdot[:, 0] = path.size * f * cs
        rdot[:, 1] = path.size * f * np.cos(2.0 * th)
    else:
        return None
    if type(heading) is ConstantHeading:
        phi = np.full(n, float(heading.value))
        phidot = np.zeros(n)
    elif type(heading) is HeadingRate:
        phi = heading.initial + heading.omega * times
        phidot = np.full(n, float(heading.omega))
    else:
        return None
    return r, rdot, phi, phidot
