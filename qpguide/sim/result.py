"""The result of one closed-loop simulation: time series only, no controller objects.

Reporting reads this type and nothing else (graphics read only data).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["SimResult"]

Array = NDArray[np.float64]


@dataclass
class SimResult:
    """Time series of one run.

    States are sampled at the guidance instants ``t_k = k dt``, ``k = 0..K``;
    commands are held over ``[t_k, t_{k+1})`` and have ``K`` rows.

    Attributes
    ----------
    t : (K+1,) array
        Time [s].
    pose : (K+1, 3) array
        ``(x, y, phi)`` [m, m, rad]; ``phi`` is not wrapped.
    ref_r, ref_rdot : (K+1, 2) arrays
        Reference position [m] and velocity [m/s].
    ref_phi, ref_phidot : (K+1,) arrays
        Reference heading [rad] and rate [rad/s].
    e_r : (K+1,) array
        ``|r_d - r|`` [m].
    e_phi : (K+1,) array
        ``phi_d - phi`` wrapped to ``(-pi, pi]`` [rad].
    qdot_cmd : (K, N) array
        Commanded wheel speeds [rad/s].
    qdot : (K, N) array
        Wheel speeds realised by the plant (kinematic plant: the rigid-body
        projection ``J J^+ qdot_cmd``; dynamic plant: the value at ``t_{k+1}``).
    twist : (K, 3) array
        Realised body twist ``(vx, vy, w)`` [m/s, m/s, rad/s].
    weights, capacities : (K, n_tasks) arrays
        Task weights and capacities per step (NaN where undefined).
    saturated : (K,) bool array
        The controller limited the command on this step.
    solve_time : (K,) array
        Wall time of each ``command`` call [s].
    qdot_max : (N,) array
        Wheel limits [rad/s].
    task_names : list of str
        Task order of ``weights`` and ``capacities``.
    fallbacks : int
        Solver fallbacks counted by the controller over the run.
    meta : dict
        Robot, controller, priority, plant, ``dt`` and options (JSON-able).
    signals : dict of str to array
        Plant-specific series (dynamic plant: voltages, currents, torques, ...).
    """

    t: Array
    pose: Array
    ref_r: Array
    ref_rdot: Array
    ref_phi: Array
    ref_phidot: Array
    e_r: Array
    e_phi: Array
    qdot_cmd: Array
    qdot: Array
    twist: Array
    weights: Array
    capacities: Array
    saturated: NDArray[np.bool_]
    solve_time: Array
    qdot_max: Array
    task_names: list[str]
    fallbacks: int = 0
    meta: dict[str, Any] = field(default_factory=dict)
    signals: dict[str, Array] = field(default_factory=dict)

    _ARRAYS = ("t", "pose", "ref_r", "ref_rdot", "ref_phi", "ref_phidot", "e_r", "e_phi",
               "qdot_cmd", "qdot", "twist", "weights", "capacities", "saturated",
               "solve_time", "qdot_max")

    @property
    def dt(self) -> float:
        """Guidance period [s]."""
        return float(self.t[1] - self.t[0])

    def to_npz(self, path: str | Path) -> None:
        """Write to ``path`` (``.npz``, no pickles). Not atomic: see the study runner."""
        arrays = {k: getattr(self, k) for k in self._ARRAYS}
        arrays.update({f"signal__{k}": v for k, v in self.signals.items()})
        header = {"task_names": self.task_names, "fallbacks": self.fallbacks, "meta": self.meta}
        arrays["header_json"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
        with open(path, "wb") as f:
            np.savez_compressed(f, **arrays)

    @classmethod
    def from_npz(cls, path: str | Path) -> SimResult:
        """Read a file written by :meth:`to_npz`."""
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(bytes(z["header_json"]).decode())
            kw: dict[str, Any] = {k: z[k] for k in cls._ARRAYS}
            signals = {k[len("signal__"):]: z[k] for k in z.files if k.startswith("signal__")}
        return cls(**kw, task_names=list(header["task_names"]), fallbacks=int(header["fallbacks"]),
                   meta=dict(header["meta"]), signals=signals)
