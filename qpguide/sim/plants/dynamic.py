"""The dynamic plant: rigid body plus DC motors, no slip, integrated by generated RK4 code.

The equations of :mod:`qpguide.robot.dynamics` are integrated by fixed-step RK4 in each
low-level period by a generated CasADi function
(:func:`~qpguide.robot.dynamics.casadi_plant_step`) called through preallocated buffers,
so Python only runs the low-level law; the loop structure is :mod:`.motor_driven`.

Result (``t_{k+1}`` values): ``qdot``, ``twist``; ``signals`` per guidance step:
``voltage`` (last applied) [V], ``current`` [A], ``torque`` [N m], ``traction_ratio``
(peak over the step of demanded ground force over ``mu`` times the normal load, per
wheel; > 1: the tyre would slip) and ``pose_measured``. ``meta`` adds ``traction_peak``,
``traction_exceeded`` and ``wheel_lift`` (a wheel's normal load fell to zero or below:
its ratio is ``inf`` and the no-slip, no-tilt model is invalid from there on).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide import validate
from qpguide.errors import OptionError, SimulationError
from qpguide.lowlevel import LowLevelController
from qpguide.robot.dynamics import DynamicModel, casadi_plant_step, plant_substeps
from qpguide.robot.model import Robot
from qpguide.sim.plants.base import IdCache, PlantRun
from qpguide.sim.plants.motor_driven import (
    LoopTiming,
    MotorDrivenPlant,
    MotorDrivenRun,
    check_voltage,
)

__all__ = ["DynamicPlant", "TRACTION_LIMIT"]

Array = NDArray[np.float64]

TRACTION_LIMIT = 1.0
"""The dynamic plant's slip rule: the no-slip model demands a ground force, and a
wheel counts as slipping (``traction_exceeded``) where that force is strictly above
``mu`` times its normal load, a traction ratio strictly above this."""

_STEPS: IdCache[Any] = IdCache()


def _plant_step(model: DynamicModel, period: float, substeps: int, compiled: bool) -> Any:
    """The generated plant step, cached per robot, parameters, motor model and step."""
    def build() -> Any:
        try:
            return casadi_plant_step(model, period, substeps, compiled=compiled)
        except RuntimeError as exc:
            if not compiled:
                raise
            raise OptionError(f"compiled=True: CasADi could not compile the plant step "
                              f"({exc}); install a C compiler (gcc) or use compiled=False"
                              ) from None

    return _STEPS.get((model.robot, model.params),
                      (model.motor_model, period, substeps, compiled), build)


class _DynamicRun(MotorDrivenRun):
    """One run: two state buffers that feed each other through the generated step."""

    def __init__(self, plant: DynamicPlant, pose0: tuple[float, float, float], dt: float,
                 n_steps: int, timing: LoopTiming, model: DynamicModel, n_sub: int,
                 ll: LowLevelController) -> None:
        super().__init__(plant, pose0, dt, n_steps, timing, ll)
        N = self.N
        self.n_sub = n_sub
        self.model = model
        self.compiled = plant.compiled
        step = _plant_step(model, self.Ts, n_sub, plant.compiled)
        # Two buffers that feed each other: tick j reads state[s] and writes state[1 - s],
        # so no array is copied in the loop.
        self.states = (np.zeros(model.n_states), np.zeros(model.n_states))
        self.states[0][0:3] = pose0
        self.peaks = (np.zeros(N), np.zeros(N))
        self.auxs = (np.zeros(3 * N), np.zeros(3 * N))
        self.ub = np.zeros(N)
        self.evals = []
        self._keep = []
        for a in (0, 1):
            buf, ev = step.buffer()
            buf.set_arg(0, self.states[a].data)
            buf.set_arg(1, self.ub.data)
            buf.set_arg(2, self.peaks[a].data)
            buf.set_res(0, self.states[1 - a].data)
            buf.set_res(1, self.auxs[a].data)
            buf.set_res(2, self.peaks[1 - a].data)
            self.evals.append(ev)
            self._keep.append(buf)
        self.qd: list[float] = self.zeros
        self.s = 0

    def advance(self, k: int, qdot_cmd: Array) -> None:
        self.measured[k] = self._k_measured
        N, ticks, Ts = self.N, self.ticks, self.Ts
        states, peaks, auxs, evals, ub = self.states, self.peaks, self.auxs, self.evals, self.ub
        sensor = self.sensor
        per_tick = sensor.per_tick
        odometry = sensor.odometry
        zeros = self.zeros
        ll = self.ll
        qd = self.qd
        volt = self.volt
        s = self.s
        t = k * self.dt
        qref = qdot_cmd.tolist()
        late = None if self.setpoints is None else self.setpoints.step(k, qref)
        between = self.between[k]
        peaks[s].fill(0.0)
        aux = auxs[s]
        for j in range(ticks):
            if late is not None:
                qref = late[j]
            volt = ll.voltage(qref, zeros, qd)
            if not math.isfinite(sum(volt)):  # one float test per tick; sums may overflow
                check_voltage(volt, ll, t + j * Ts)
            ub[:] = volt
            evals[s]()
            aux = auxs[s]
            s ^= 1
            qd_new = aux[:N].tolist()
            xn = states[s]
            between[j] = xn[:3]
            if per_tick:
                inc = ([0.5 * (a + b) * Ts for a, b in zip(qd, qd_new, strict=True)]
                       if odometry else zeros)
                sensor.tick((float(xn[0]), float(xn[1]), float(xn[2])), inc)
            qd = qd_new
        xb = states[s]
        if not math.isfinite(float(xb.sum())):
            raise SimulationError(
                f"dynamic plant: the state became non-finite at t = {t + self.dt:.4g} s "
                f"(state {xb.tolist()}); raise 'substeps' or check the dynamics parameters")
        pose = (float(xb[0]), float(xb[1]), float(xb[2]))
        sensor.end_step(pose)
        self.pose = pose
        self.twist = (float(xb[3]), float(xb[4]), float(xb[5]))
        self.qdot = aux[:N].copy()  # aux is a buffer the next step overwrites
        self.voltage[k] = volt
        self.current[k] = aux[N:2 * N]
        self.torque[k] = aux[2 * N:3 * N]
        self.ratio[k] = peaks[s]
        self.qd, self.volt, self.s = qd, volt, s

    def finish(self) -> tuple[dict[str, Any], dict[str, Array]]:
        meta, signals = self.record("dynamic", self.model.motor_model, TRACTION_LIMIT,
                                    inclusive=False)
        meta.update(substeps=self.n_sub, compiled=self.compiled)
        return meta, signals


class DynamicPlant(MotorDrivenPlant):
    """Rigid body plus DC motors behind a low-level loop (module docstring).

    Parameters
    ----------
    robot, lowlevel, **options
        As for :class:`~qpguide.sim.plants.motor_driven.MotorDrivenPlant`.
    substeps : int, optional
        RK4 steps per low-level period; default from the time constants, steps of at
        most ``L / (2R)`` with the inductive motor
        (:func:`~qpguide.robot.dynamics.plant_substeps`).
    compiled : bool
        Compile the plant step to C (:func:`~qpguide.robot.dynamics.casadi_plant_step`).
    """

    name = "dynamic"

    def __init__(self, robot: Robot, lowlevel: str | LowLevelController | None = None, *,
                 substeps: int | None = None, compiled: bool = False, **options: Any) -> None:
        super().__init__(robot, lowlevel, **options)
        if substeps is not None:
            substeps = validate.integer("substeps", substeps, minimum=1,
                                        fix="a whole number >= 1 of RK4 steps per low-level "
                                            "period")
        self.substeps = substeps
        self.compiled = validate.boolean("compiled", compiled)

    def start(self, pose0: tuple[float, float, float], dt: float, n_steps: int) -> PlantRun:
        timing = self.timing(dt)
        model = self.motor_model(timing.period)
        ll = self.lowlevel_loop(model, timing.period)
        n_sub = plant_substeps(model, timing.period) if self.substeps is None else self.substeps
        return _DynamicRun(self, pose0, dt, n_steps, timing, model, n_sub, ll)
