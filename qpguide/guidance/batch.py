"""The closed-form laws over a batch of ``B`` runs: one command of every run at once.

Each run's command is :func:`run_command`, the same two functions the controller
runs alone (so a batched run equals it bit for bit), with the run's own gains
``Kr``, ``Kphi`` and capacity ``c1`` (:class:`BatchLaw`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide import validate
from qpguide.errors import NonFiniteInputError, OptionError
from qpguide.guidance.base import GuidanceLaw, TaskGuidance, first_capacity
from qpguide.tasks import position_gain, task_terms
from qpguide.util.jit import kernel

__all__ = ["BatchLaw", "batchable", "run_command", "law_command", "overflow_error"]

Array = NDArray[np.float64]


@kernel
def law_command(ws: Array, n: int, ja_inf: float, position_first: bool, c1: float,
                pffx: float, pffy: float, pfbx: float, pfby: float, wff: float,
                wfb: float) -> tuple[bool, bool]:
    """The law a generic kernel calls: bound by :func:`~qpguide.util.jit.specialise` to a
    law class's ``kernel`` (:mod:`qpguide.guidance.workspace`)."""
    raise NotImplementedError("law_command: specialise the kernel that calls it to a law")


@kernel
def run_command(ws: Array, n: int, ja_inf: float, position_first: bool, x: float, y: float,
                phi: float, r_x: float, r_y: float, rdot_x: float, rdot_y: float,
                phi_d: float, phidot_d: float, k11: float, k12: float, k22: float,
                kphi: float, c1: float
                ) -> tuple[float, float, float, float, float, bool, bool]:
    """One run's command at the pose ``(x, y, phi)``: :func:`~qpguide.tasks.task_terms`,
    then :func:`law_command`; returns ``(ex, ey, e_phi, cos_phi, sin_phi, saturated,
    finite)``, the command and the reports in the workspace."""
    ex, ey, e_phi, c, s, pffx, pffy, pfbx, pfby, wff, wfb = task_terms(
        x, y, phi, r_x, r_y, rdot_x, rdot_y, phi_d, phidot_d, k11, k12, k22, kphi)
    sat, ok = law_command(ws, n, ja_inf, position_first, c1, pffx, pffy, pfbx, pfby, wff, wfb)
    return ex, ey, e_phi, c, s, sat, ok


def batchable(controller: GuidanceLaw) -> bool:
    """Whether ``controller`` has a batched form (:class:`BatchLaw`)."""
    return isinstance(controller, TaskGuidance) and controller.batchable()


def overflow_error(run: int) -> NonFiniteInputError:
    """The error for run ``run``'s non-finite command (the inputs are finite)."""
    return NonFiniteInputError(f"non-finite command of run {run} of the batch: the inputs "
                               "are finite but the command overflows: check the start "
                               "poses and the reference")


def _per_run(name: str, value: ArrayLike | None, default: float, size: int) -> Array:
    if value is None:
        return np.full(size, default)
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full(size, float(a))
    if a.shape != (size,):
        raise OptionError(f"{name}: must be one value per run ({size}), got shape {a.shape}")
    return np.ascontiguousarray(a)


class BatchLaw:
    """The batched form of a closed-form law (module docstring).

    Parameters
    ----------
    controller : TaskGuidance
        A batchable law (:func:`batchable`), whose gains and ``c1`` are the default.
    size : int
        ``B``, runs in the batch.
    kr, kphi, c1 : (B,) array_like, optional
        Each run's ``Kr`` [1/s] (also (B, 2, 2)), ``Kphi`` [1/s] and ``c_1`` (a law
        with that option: ``sigma``, ``exact``).

    Raises
    ------
    OptionError
        A law without a batched form, a gain of the wrong shape or value.
    """

    def __init__(self, controller: GuidanceLaw, size: int, *, kr: ArrayLike | None = None,
                 kphi: ArrayLike | None = None, c1: ArrayLike | None = None) -> None:
        if not batchable(controller):
            raise OptionError(f"simulate_batch: controller {controller.name!r} has no batched "
                              "form (a closed-form law whose class declares its kernel; exact "
                              "only without a_max); run it with qpguide.simulate")
        assert isinstance(controller, TaskGuidance)
        self.controller = controller
        self.kernel = type(controller).kernel
        self.size = size = int(size)
        k11, k12, k22 = controller.position_task.kr
        if kr is None:
            self.k11, self.k12, self.k22 = (np.full(size, k) for k in (k11, k12, k22))
        else:
            K = np.asarray(kr, dtype=float)
            if K.ndim == 0:
                K = np.full(size, float(K))
            if K.shape == (size,):
                gains = [position_gain(float(k)) for k in K]
            elif K.shape == (size, 2, 2):
                gains = [position_gain(k) for k in K]
            else:
                raise OptionError(f"kr: must be one gain per run, shape ({size},) or "
                                  f"({size}, 2, 2), got {K.shape}")
            self.k11, self.k12, self.k22 = (np.array(g) for g in zip(*gains, strict=True))
        self.kphi = _per_run("kphi", kphi, controller.heading_task.kphi, size)
        for v in self.kphi:
            validate.positive("kphi", float(v), "1/s")
        self.has_c1 = "c1" in type(controller).batch_options
        if self.has_c1:
            self.c1 = _per_run("c1", c1, controller.c1, size)  # type: ignore[attr-defined]
            for v in self.c1:
                first_capacity(float(v))
        elif c1 is not None:
            raise OptionError(f"c1: {controller.name!r} has no capacity c1; give it only for "
                              "a law with that option (sigma, exact)")
        else:
            self.c1 = np.ones(size)  # (unused by the law)
        self.position_first = controller.priority == "position"

    def gains(self, i: int) -> dict[str, Any]:
        """Run ``i``'s options as :meth:`GuidanceLaw.describe` gives them."""
        out: dict[str, Any] = {"kr": [[float(self.k11[i]), float(self.k12[i])],
                                      [float(self.k12[i]), float(self.k22[i])]],
                               "kphi": float(self.kphi[i])}
        if self.has_c1:
            out["c1"] = float(self.c1[i])
        return out
