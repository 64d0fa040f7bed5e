"""The closed loop of :func:`~qpguide.sim.batch.simulate_batch`, compiled by numba.

:func:`closed_loop` advances every run of the batch through every step, doing per step
and run what :func:`~qpguide.sim.simulate.simulate` does on the kinematic plant,
operation for operation: the law's command (:func:`~qpguide.guidance.batch.run_command`,
on the reference samples as a ``(K + 1, 6)`` array), the body twist ``J^+ qdot_cmd``
summed in wheel order, the exact pose step
(:func:`~qpguide.robot.kinematics.integrate_pose`) and the series of
:class:`~qpguide.sim.batch.BatchResult`. It is specialised per law and compiled
(:mod:`qpguide.util.jit`; ``kernel="numpy"`` runs the same functions as plain Python),
and runs the batch in blocks of :data:`BLOCK` runs, each through every step. A command
that is not finite stops it; the caller raises the error.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide.guidance.batch import run_command
from qpguide.guidance.workspace import ROW_CAPACITIES, ROW_Q, ROW_WEIGHTS, workspace
from qpguide.robot.kinematics import integrate_pose
from qpguide.util import jit
from qpguide.util.jit import compiled, kernel, specialise

__all__ = ["closed_loop", "loop_for", "BLOCK", "loaded_from_cache"]

Array = NDArray[np.float64]

BLOCK = 256
"""Runs advanced together through every step, so that their state (poses, gains, previous
commands) stays in the core's cache (blocks of 64 to 512 run about as fast)."""


@kernel
def closed_loop(position_first: bool, refs: Array, steps: int, dt: float,
                x: Array, y: Array, phi: Array, k11: Array, k12: Array, k22: Array,
                kphi: Array, c1: Array, J: Array, J_pinv: Array, qmax: Array, full: bool,
                e_r: Array, e_phi: Array, load: Array, saturated: NDArray[np.bool_],
                change_load: Array, change_peak: Array, pose: Array, qdot_cmd: Array,
                twist: Array, weights: Array, capacities: Array, block: int
                ) -> tuple[int, int]:
    """Advance the runs from ``(x, y, phi)`` (updated in place) through ``steps`` steps, in
    blocks of ``block`` runs, writing the series at rows ``0 .. steps - 1`` (``pose`` at
    ``1 .. steps``; the full series only with ``full``).

    Returns ``(-1, -1)``, or the first step at which a command is not finite and, within
    it, the first such run (the poses and series are then partial).
    """
    B = x.size
    N = qmax.size
    ws, ja_inf = workspace(J, qmax)
    q_prev = np.zeros((B, N))
    bad_step, bad_run = -1, -1
    for first in range(0, B, block):
        last = min(first + block, B)
        # after a refused command, a block need not run past the step it was refused at
        n_steps = steps if bad_step < 0 else bad_step + 1
        refused = False
        for k in range(n_steps):
            r_x, r_y, rdot_x, rdot_y = refs[k, 0], refs[k, 1], refs[k, 2], refs[k, 3]
            phi_d, phidot_d = refs[k, 4], refs[k, 5]
            for i in range(first, last):
                phi_i = phi[i]
                # the law's command into ws[ROW_Q], its reports into ws[ROW_WEIGHTS] and
                # ws[ROW_CAPACITIES]
                ex, ey, eph, _, _, sat, ok = run_command(
                    ws, N, ja_inf, position_first, x[i], y[i], phi_i, r_x, r_y, rdot_x, rdot_y,
                    phi_d, phidot_d, k11[i], k12[i], k22[i], kphi[i], c1[i])
                if not ok:
                    if bad_step < 0 or k < bad_step:  # (blocks go in run order)
                        bad_step, bad_run = k, i
                    refused = True
                    break
                # the errors of the true pose at t_k; np.hypot, the C library's in either
                # interpreter (Python's math.hypot rounds otherwise on some arguments)
                e_r[k, i] = np.hypot(ex, ey)
                e_phi[k, i] = eph
                # J^+ q, summed in wheel order (twists / twist_map)
                q0 = ws[ROW_Q, 0]
                vx = J_pinv[0, 0] * q0
                vy = J_pinv[1, 0] * q0
                om = J_pinv[2, 0] * q0
                for j in range(1, N):
                    qj = ws[ROW_Q, j]
                    vx = vx + J_pinv[0, j] * qj
                    vy = vy + J_pinv[1, j] * qj
                    om = om + J_pinv[2, j] * qj
                # the metrics' series: the bound's load, the change from the previous command
                peak_load = 0.0
                cl = 0.0
                cp = 0.0
                for j in range(N):
                    qj = ws[ROW_Q, j]
                    m = qmax[j]
                    z = math.fabs(qj) / m
                    d = math.fabs(qj - q_prev[i, j])
                    dn = d / m
                    if j == 0:
                        peak_load, cl, cp = z, dn, d
                    else:
                        if z > peak_load:
                            peak_load = z
                        cl = cl + dn
                        if d > cp:
                            cp = d
                    q_prev[i, j] = qj
                load[k, i] = peak_load
                change_load[k, i] = cl / N
                change_peak[k, i] = cp
                saturated[k, i] = sat
                if full:
                    for j in range(N):
                        qdot_cmd[k, j, i] = ws[ROW_Q, j]
                    twist[k, 0, i] = vx
                    twist[k, 1, i] = vy
                    twist[k, 2, i] = om
                    for h in range(4):
                        weights[k, h, i] = ws[ROW_WEIGHTS, h]
                        capacities[k, h, i] = ws[ROW_CAPACITIES, h]
                # the exact pose step under the twist held over dt
                xn, yn, pn = integrate_pose(x[i], y[i], phi_i, vx, vy, om, dt)
                x[i] = xn
                y[i] = yn
                phi[i] = pn
                if full:
                    pose[k + 1, 0, i] = xn
                    pose[k + 1, 1, i] = yn
                    pose[k + 1, 2, i] = pn
            if refused:
                break
    return bad_step, bad_run


def loop_for(law: Any) -> Any:
    """:func:`closed_loop` calling ``law`` (a law class's ``kernel``), compiled."""
    return compiled(specialise(closed_loop, law_command=law))


def loaded_from_cache(law: Any) -> bool:
    """Whether this process loaded ``law``'s loop from numba's disk cache (not compiled it)."""
    return jit.loaded_from_cache(specialise(closed_loop, law_command=law))
