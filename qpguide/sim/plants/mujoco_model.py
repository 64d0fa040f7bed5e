"""The MuJoCo model of a robot: generated from its model file, or a user's own MJCF file.

Generated model (``docs/user-guide/plants.md``), any number of omni or mecanum wheels:

- **chassis**: a free body whose origin is ``c`` on the floor; its mass, centre of mass
  and yaw inertia make the whole robot's ``m``, ``dynamics.com_offset``,
  ``dynamics.com_height`` and ``dynamics.yaw_inertia`` (wheels locked); roll and pitch
  inertias half the yaw's (an assumption).
- **wheel h**: a hinge about ``n_h`` at ``b_h``, height ``rho_h``, with armature ``G^2 Jm``,
  the viscous friction as damping and the Coulomb friction as ``frictionloss``; mass
  ``2 I / rho^2`` (a disc, an assumption), :data:`ROLLER_MASS_FRACTION` of it in the
  rollers; the hub makes the spin inertia exactly ``dynamics.wheel.spin_inertia``.
- **rollers**: passive hinges, ellipsoids of semi-axes ``(r, r, h)``, ``r = rho sin(pi /
  n)``, ``h^2 = r^2 + r (rho - r) / cos^2 gamma`` (the wheel's curvature at the contact),
  centred at ``rho - r`` from the hub, axis tangent to the wheel circle turned by
  ``gamma``; they collide only with the floor.

A user's MJCF (``[contact] mjcf``) is loaded as it is: ``wheel_joints`` names its wheel
hinges in ``[[wheel]]`` order, the chassis is the body of its free joint (or
``chassis_body``), every geom below a wheel joint's body is that wheel's; it needs
elliptic cones, ``condim >= 3`` on the wheel geoms and one friction coefficient per
wheel against the surroundings. Every compiled model carries one contact sensor per
wheel (:attr:`MujocoModel.contact_sensors`), and settles at rest on its rollers before a
run (:attr:`MujocoModel.settled`). MuJoCo's warnings go to :func:`mujoco_warnings`, never
to ``MUJOCO_LOG.TXT``.
"""

from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide.errors import ModelError
from qpguide.robot.contact import ContactParams
from qpguide.robot.dynparams import GRAVITY
from qpguide.robot.model import Robot
from qpguide.sim.plants.base import IdCache
from qpguide.util.jit import kernel

__all__ = ["MujocoModel", "build_model", "generate_mjcf", "mujoco_warnings",
           "physics_step_function", "struct_address", "CONTACT_SLOT",
           "ROLLER_MASS_FRACTION", "SETTLE_TIME", "MAX_SETTLE_STEPS", "wheel_mass", "quat_yaw",
           "yaw_quat", "quat_mul"]

Array = NDArray[np.float64]

ROLLER_MASS_FRACTION = 0.3
"""Share of a wheel's mass in its rollers (generated model)."""

MAX_SETTLE_STEPS = 200_000
"""Most MuJoCo steps of the settling drop (``SETTLE_TIME / timestep``); a ``[contact]
timestep`` so small that settling would take more is refused (ModelError)."""

SETTLE_TIME = 0.3
"""Time the robot is left at rest on its rollers before a run [s]."""

_TINY_INERTIA = 1e-9


def _v(x: Any) -> str:
    return " ".join(f"{float(v):.12g}" for v in np.atleast_1d(x))


@dataclass(frozen=True)
class RollerGeometry:
    """Rollers of one wheel: count, radius ``r`` and semi-length ``h`` [m]."""

    count: int
    radius: float
    half_length: float


def roller_geometry(rho: float, gamma: float, count: int) -> RollerGeometry:
    """Rollers of a wheel of radius ``rho`` [m], roller angle ``gamma`` [rad] (module docstring)."""
    r = rho * math.sin(math.pi / count)
    h = math.sqrt(r * r + r * (rho - r) / math.cos(gamma) ** 2)
    return RollerGeometry(count, r, h)


def _roller_frames(gamma: float, count: int) -> list[tuple[Array, Array]]:
    """``(e_r, y_axis)`` of each roller in the wheel frame (z = hub axis, x = up); its x axis
    is ``e_r``."""
    out = []
    ez = np.array([0.0, 0.0, 1.0])
    for j in range(count):
        th = 2.0 * math.pi * j / count
        er = np.array([math.cos(th), math.sin(th), 0.0])
        et = np.array([-math.sin(th), math.cos(th), 0.0])
        axis = math.cos(gamma) * et - math.sin(gamma) * ez
        yr = np.cross(axis, er)
        out.append((er, yr))
    return out


def wheel_mass(spin: float, rho: float) -> float:
    """Mass [kg] of a generated wheel: a disc of radius ``rho`` [m] and spin inertia ``I``
    [kg m^2], ``2 I / rho^2``."""
    return 2.0 * spin / (rho * rho)


def _wheel_masses(spin: float, rho: float, gamma: float, geo: RollerGeometry
                  ) -> tuple[float, float, float, float, float]:
    """``(wheel mass, roller mass, roller I_perp, roller I_axis, hub spin inertia)``: the hub
    takes the spin inertia the rollers' exact share leaves (at least 10 %, else the rollers
    get half the mass fraction)."""
    m_w = wheel_mass(spin, rho)
    frac = ROLLER_MASS_FRACTION
    while True:
        m_r = frac * m_w / geo.count
        r, h = geo.radius, geo.half_length
        i_perp = m_r * (r * r + h * h) / 5.0  # about axes across the roller
        i_axis = 2.0 * m_r * r * r / 5.0  # about the roller's own axis
        # The hub axis makes the angle 90 deg + gamma with the roller axis.
        s = math.sin(gamma)
        per_roller = i_perp * (1.0 - s * s) + i_axis * s * s + m_r * (rho - r) ** 2
        hub = spin - geo.count * per_roller
        if hub >= 0.1 * spin:
            return m_w, m_r, i_perp, i_axis, hub
        frac *= 0.5


def generate_mjcf(robot: Robot, contact: ContactParams, floor_friction: float | None = None,
                  chassis_yaw_inertia: float | None = None) -> str:
    """The MJCF text of ``robot``'s generated model (module docstring), with the floor's
    friction ``floor_friction`` and the chassis body's own yaw inertia [kg m^2], which
    :func:`build_model` sets so that the whole robot's is ``dynamics.yaw_inertia``."""
    p = robot.require_dynamics()
    mu_roller, mu_floor = contact.friction(p.mu)
    if floor_friction is not None:
        mu_floor = floor_friction
    solref = _v([contact.time_constant, contact.damping_ratio])
    solimp = _v(contact.impedance)
    rollers = contact.rollers_per_wheel(robot.n_wheels)
    root = ET.Element("mujoco", model=f"qpguide-{robot.name}")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(root, "option", timestep=_v(contact.timestep), integrator="implicitfast",
                  cone="elliptic", solver="Newton", gravity=_v([0.0, 0.0, -GRAVITY]))
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "geom", name="floor", type="plane", size="0 0 1", contype="1",
                  conaffinity="0", condim="3", friction=_v([mu_floor, 0.0, 0.0]),
                  solref=solref, solimp=solimp)
    chassis = ET.SubElement(world, "body", name="chassis", pos="0 0 0")
    ET.SubElement(chassis, "freejoint", name="chassis")
    wheel_bodies = []
    masses = []
    m_wheels = 0.0
    z_moment = 0.0
    for h, w in enumerate(robot.wheels):
        rho, gamma = w.radius, w.gamma
        geo = roller_geometry(rho, gamma, rollers[h])
        m_w, m_r, i_perp, i_axis, hub = _wheel_masses(float(p.wheel.spin_inertia[h]), rho,
                                                      gamma, geo)
        masses.append(m_w)
        m_wheels += m_w
        z_moment += m_w * rho
        n = np.array([math.cos(w.hub_axis), math.sin(w.hub_axis), 0.0])
        up = np.array([0.0, 0.0, 1.0])
        u = np.cross(n, up)
        body = ET.Element("body", name=f"wheel{h}", pos=_v([w.position[0], w.position[1], rho]),
                          xyaxes=_v([*up, *u]))
        ET.SubElement(body, "joint", name=f"wheel{h}", type="hinge", axis="0 0 1",
                      armature=_v(p.motor.reflected_inertia[h]),
                      damping=_v(p.wheel.viscous_friction[h]),
                      frictionloss=_v(p.wheel.coulomb_friction[h]))
        m_hub = m_w - geo.count * m_r
        # A hub of some thickness: its inertia about a diameter a little over half its spin's.
        ET.SubElement(body, "inertial", pos="0 0 0", mass=_v(m_hub),
                      diaginertia=_v([max(0.55 * hub, _TINY_INERTIA),
                                      max(0.55 * hub, _TINY_INERTIA), max(hub, _TINY_INERTIA)]))
        for j, (er, yr) in enumerate(_roller_frames(gamma, geo.count)):
            rb = ET.SubElement(body, "body", name=f"wheel{h}_roller{j}",
                               pos=_v((rho - geo.radius) * er), xyaxes=_v([*er, *yr]))
            ET.SubElement(rb, "joint", name=f"wheel{h}_roller{j}", type="hinge", axis="0 0 1",
                          damping=_v(contact.roller_damping))
            ET.SubElement(rb, "inertial", pos="0 0 0", mass=_v(m_r),
                          diaginertia=_v([i_perp, i_perp, i_axis]))
            ET.SubElement(rb, "geom", type="ellipsoid",
                          size=_v([geo.radius, geo.radius, geo.half_length]), contype="0",
                          conaffinity="1", condim="3", friction=_v([mu_roller, 0.0, 0.0]),
                          solref=solref, solimp=solimp, mass="0")
        wheel_bodies.append(body)
    m_c = p.mass - m_wheels
    if m_c <= 0.05 * p.mass:
        raise ModelError(
            f"{robot.source}: field 'dynamics.mass': {p.mass} kg leaves "
            f"{m_c:.3g} kg for the chassis once the wheels take {m_wheels:.3g} kg (2 I / rho^2 "
            "each, from dynamics.wheel.spin_inertia); raise the mass or lower the spin inertia")
    z_c = (p.mass * p.com_height - z_moment) / m_c
    dx, dy = (float(v) for v in p.com_offset)
    # The total centre of mass must be com_offset: shift the chassis's for the wheels'.
    wx = sum(m_w * w.position[0] for m_w, w in zip(masses, robot.wheels, strict=True))
    wy = sum(m_w * w.position[1] for m_w, w in zip(masses, robot.wheels, strict=True))
    cx = (p.mass * dx - wx) / m_c
    cy = (p.mass * dy - wy) / m_c
    iz = p.yaw_inertia if chassis_yaw_inertia is None else chassis_yaw_inertia
    ET.SubElement(chassis, "inertial", pos=_v([cx, cy, z_c]), mass=_v(m_c),
                  diaginertia=_v([p.yaw_inertia / 2, p.yaw_inertia / 2, max(iz, _TINY_INERTIA)]))
    for body in wheel_bodies:
        chassis.append(body)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


@dataclass(frozen=True, eq=False)
class MujocoModel:
    """A compiled MuJoCo model of a robot and what the plant needs to read it.

    Attributes
    ----------
    xml, source : str
        The MJCF text; ``"generated"`` or the user's file.
    wheel_dofs, wheel_qpos : (N,) int arrays
        Velocity and position addresses of the wheel hinges.
    free_qpos, free_dof : int
        Addresses of the chassis's free joint.
    geom_wheel : (ngeom,) int array
        Wheel of each geom (-1: none, e.g. the floor).
    rollers : tuple of RollerGeometry
        Generated rollers (empty for a user's model).
    settled : (nq,) array
        ``qpos`` at rest on the rollers at the origin, heading 0.
    mu : float
        Friction of the wheel-floor contacts (the larger of the pair).
    contact_sensors : (N, 2) int array
        Per wheel, its contact sensor's ``sensordata`` address and contact count
        (:data:`CONTACT_SLOT` values each, zeros past the last contact).
    wheel_mu : (N,) array
        Friction coefficient of each wheel's contacts.
    """

    model: Any
    xml: str
    source: str
    wheel_dofs: NDArray[np.int64]
    wheel_qpos: NDArray[np.int64]
    free_qpos: int
    free_dof: int
    chassis_body: int
    geom_wheel: NDArray[np.int64]
    rollers: tuple[RollerGeometry, ...]
    settled: Array
    mu: float
    contact_sensors: NDArray[np.int64]
    wheel_mu: Array

    def describe(self) -> str:
        """A summary for ``check-model``."""
        m = self.model
        opt = m.opt
        mj = _mujoco()
        integrator = str(mj.mjtIntegrator(opt.integrator).name).removeprefix("mjINT_").lower()
        lines = [f"contact physics (MuJoCo {mj.__version__}, {self.source} model): "
                 f"{m.nbody - 1} bodies, {m.nv} degrees of freedom, step {opt.timestep * 1e3:g} "
                 f"ms, {integrator}, elliptic cones, Newton solver"]
        if self.rollers:
            g = self.rollers[0]
            same = all(r == g for r in self.rollers)
            for h, r in enumerate(self.rollers if not same else self.rollers[:1]):
                who = "every wheel" if same else f"wheel {h + 1}"
                lines.append(f"  {who}: {r.count} rollers, ellipsoids r = {r.radius * 1e3:.2f} "
                             f"mm, h = {r.half_length * 1e3:.2f} mm")
        g0 = int(np.flatnonzero(self.geom_wheel >= 0)[0])
        lines.append(f"  friction {self.mu:.3g} (roller-floor), contact solref "
                     f"{_v(m.geom_solref[g0])}, solimp {_v(m.geom_solimp[g0])}")
        z0 = float(self.settled[self.free_qpos + 2])
        lines.append(f"  at rest the rollers sink {abs(z0) * 1e3:.3f} mm into the soft contact")
        return "\n".join(lines)


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError:
        raise ModelError("plant='mujoco' needs MuJoCo: pip install mujoco") from None
    return mujoco


def struct_address(struct: Any) -> int:
    """The address of the C struct behind a bindings' ``MjModel`` or ``MjData`` (their
    ``_address``, which has no public name; read here only)."""
    return int(struct._address)


@functools.cache
def physics_step_function() -> Any:
    """MuJoCo's ``mj_step(const mjModel*, mjData*)`` as a ctypes function, for compiled code.

    From the library the bindings run on, checked by seeing their warning handler through
    it (so that both share MuJoCo's state); looked up once per process. A
    :class:`ModelError` when the library is missing or another copy.
    """
    import ctypes
    import glob
    import os

    mj = _mujoco()
    where = os.path.dirname(mj.__file__)
    found = sorted(p for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll")
                   for p in glob.glob(os.path.join(where, pattern)))
    if not found:
        raise ModelError(f"plant='mujoco': no MuJoCo library in {where}; reinstall mujoco")
    lib = ctypes.CDLL(found[0])
    handler = ctypes.c_void_p.in_dll(lib, "mju_user_warning")
    outside = handler.value
    with mujoco_warnings():
        inside = handler.value
    if not inside or inside == outside:
        raise ModelError(f"plant='mujoco': {found[0]} is not the MuJoCo library the Python "
                         "bindings run on; reinstall mujoco")
    fn = lib.mj_step
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    fn.restype = None
    return fn


def _compile(xml: str, where: str) -> Any:
    mj = _mujoco()
    try:
        return mj.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise ModelError(f"{where}: MuJoCo refused the model: {exc}") from None


def _subtree_geoms(model: Any, body: int) -> list[int]:
    bodies = {body}
    for b in range(body + 1, model.nbody):  # MuJoCo numbers a parent before its children
        if int(model.body_parentid[b]) in bodies:
            bodies.add(b)
    return [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in bodies]


def _locate(model: Any, robot: Robot, contact: ContactParams, where: str
            ) -> tuple[NDArray[np.int64], NDArray[np.int64], int, int, int, NDArray[np.int64]]:
    """Wheel dofs and qpos addresses, the free joint, the chassis body, the geom-wheel map."""
    mj = _mujoco()
    names = contact.wheel_joints or tuple(f"wheel{h}" for h in range(robot.n_wheels))
    dofs, qpos, bodies = [], [], []
    for h, name in enumerate(names):
        jid = mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            known = [mj.mj_id2name(model, mj.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)]
            raise ModelError(f"{where}: field 'contact.wheel_joints[{h}]': no joint {name!r} in "
                             f"the MJCF model (its joints: {', '.join(n for n in known if n)})")
        if int(model.jnt_type[jid]) != int(mj.mjtJoint.mjJNT_HINGE):
            raise ModelError(f"{where}: field 'contact.wheel_joints[{h}]': joint {name!r} is not "
                             "a hinge; name the wheel's hinge joint")
        dofs.append(int(model.jnt_dofadr[jid]))
        qpos.append(int(model.jnt_qposadr[jid]))
        bodies.append(int(model.jnt_bodyid[jid]))
    free = [j for j in range(model.njnt) if int(model.jnt_type[j]) == int(mj.mjtJoint.mjJNT_FREE)]
    if contact.chassis_body is not None:
        cid = mj.mj_name2id(model, mj.mjtObj.mjOBJ_BODY, contact.chassis_body)
        if cid < 0:
            raise ModelError(f"{where}: field 'contact.chassis_body': no body "
                             f"{contact.chassis_body!r} in the MJCF model")
        free = [j for j in free if int(model.jnt_bodyid[j]) == cid]
    if len(free) != 1:
        raise ModelError(f"{where}: field 'contact.chassis_body': the MJCF model needs exactly one "
                         f"free joint on the chassis, found {len(free)} (name the chassis body)")
    fj = free[0]
    geom_wheel = np.full(model.ngeom, -1, dtype=np.int64)
    for h, b in enumerate(bodies):
        for g in _subtree_geoms(model, b):
            geom_wheel[g] = h
    if np.any(np.bincount(geom_wheel[geom_wheel >= 0], minlength=len(bodies)) == 0):
        raise ModelError(f"{where}: field 'contact.wheel_joints': a wheel joint's body has no "
                         "geoms that could touch the floor")
    return (np.array(dofs), np.array(qpos), int(model.jnt_qposadr[fj]), int(model.jnt_dofadr[fj]),
            int(model.jnt_bodyid[fj]), geom_wheel)


class mujoco_warnings:  # noqa: N801 -- used as a function: ``with mujoco_warnings() as heard``
    """Inside the block, MuJoCo's warnings go to the list it yields (not to
    ``MUJOCO_LOG.TXT``); the previous handler is restored on exit. A class, not a
    generator: the plant enters it once per guidance step."""

    def __init__(self) -> None:
        self._mj = _mujoco()
        self.heard: list[str] = []
        self._previous: Any = None

    def __enter__(self) -> list[str]:
        self._previous = self._mj.get_mju_user_warning()
        self._mj.set_mju_user_warning(self.heard.append)
        return self.heard

    def __exit__(self, *exc: object) -> None:
        self._mj.set_mju_user_warning(self._previous)


def _settle(model: Any, free_qpos: int, where: str) -> Array:
    """``qpos`` at rest on the rollers: drop from contact and let the soft contact settle."""
    mj = _mujoco()
    data = mj.MjData(model)
    ratio = SETTLE_TIME / float(model.opt.timestep)
    if not ratio <= MAX_SETTLE_STEPS:
        raise ModelError(f"{where}: field 'contact.timestep': {float(model.opt.timestep)} s needs "
                         f"{ratio:.3g} steps to settle the robot on its rollers, more than "
                         f"MAX_SETTLE_STEPS = {MAX_SETTLE_STEPS}; raise the timestep")
    steps = max(1, round(ratio))
    with mujoco_warnings() as heard:
        for _ in range(steps):
            mj.mj_step(model, data)
    W = mj.mjtWarning
    bad = any(data.warning[w].number for w in (W.mjWARN_BADQACC, W.mjWARN_BADQPOS,
                                                W.mjWARN_BADQVEL))
    if bad or not np.all(np.isfinite(data.qpos)):
        said = f" [MuJoCo: {heard[0].strip()}]" if heard else ""
        raise ModelError(f"{where}: the MuJoCo model is unstable at rest{said}; check the "
                         "contact settings ([contact] timestep, time_constant) or the model")
    q = data.qpos.copy()
    q[free_qpos:free_qpos + 2] = 0.0  # back to the origin, heading 0 (tilt kept)
    yaw = quat_yaw(q[free_qpos + 3:free_qpos + 7])
    q[free_qpos + 3:free_qpos + 7] = quat_mul(yaw_quat(-yaw), q[free_qpos + 3:free_qpos + 7])
    return q


@kernel
def quat_yaw(q: Any) -> float:
    """Heading [rad] of the quaternion ``q = (w, x, y, z)``: the yaw of its z-y-x Euler angles."""
    w, x, y, z = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_quat(phi: float) -> Array:
    """Quaternion ``(w, x, y, z)`` of a rotation by ``phi`` [rad] about the vertical."""
    return np.array([math.cos(phi / 2.0), 0.0, 0.0, math.sin(phi / 2.0)])


def quat_mul(a: Array, b: Array) -> Array:
    """Hamilton product ``a b`` of quaternions ``(w, x, y, z)``."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


_MODELS: IdCache[MujocoModel] = IdCache()

CONTACT_SLOT = 9
"""Values per contact a wheel's contact sensor reports: force (normal, tangent, tangent),
normal, first tangent."""

_FIX_CONE = ('use <option cone="elliptic"/> and condim="3" (or more) on the wheels\' '
             'roller geoms')


def _user_model(path: Path, where: str) -> tuple[Any, str]:
    """The compiled user MJCF file ``path`` and its text; refused unless its cones are elliptic."""
    mj = _mujoco()
    xml = path.read_text(encoding="utf-8")
    try:
        model = mj.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise ModelError(f"{where}: field 'contact.mjcf': MuJoCo refused {path}: "
                         f"{exc}") from None
    if int(model.opt.cone) != int(mj.mjtCone.mjCONE_ELLIPTIC):
        cone = str(mj.mjtCone(int(model.opt.cone)).name).removeprefix("mjCONE_").lower()
        raise ModelError(f"{where}: field 'contact.mjcf': {path} uses {cone} friction cones; "
                         f"the plant reads contact forces of elliptic cones only ({_FIX_CONE})")
    return model, xml


def _check_user_condim(model: Any, geom_wheel: NDArray[np.int64], path: Path,
                       where: str) -> None:
    """Refuse wheel geoms whose contacts lack the two tangential directions (``condim < 3``)."""
    low = [g for g in np.flatnonzero(geom_wheel >= 0).tolist() if int(model.geom_condim[g]) < 3]
    if low:
        mj = _mujoco()
        names = [mj.mj_id2name(model, mj.mjtObj.mjOBJ_GEOM, g) or f"#{g}" for g in low[:5]]
        raise ModelError(f"{where}: field 'contact.mjcf': {path}: the wheel geoms "
                         f"{', '.join(names)}{' ...' if len(low) > 5 else ''} have condim "
                         f"{int(model.geom_condim[low[0]])}, without tangential friction "
                         f"directions ({_FIX_CONE})")


def _generated_model(robot: Robot, contact: ContactParams, floor_friction: float | None,
                     where: str) -> tuple[Any, str]:
    """The compiled generated model and its MJCF text (a second pass sets the chassis's yaw
    inertia)."""
    mj = _mujoco()
    p = robot.require_dynamics()
    first = generate_mjcf(robot, contact, floor_friction)
    model = _compile(first, where)
    # Second pass: the chassis's own yaw inertia that makes the whole robot's Jz.
    data = mj.MjData(model)
    mj.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mj.mj_fullM(model, data, M)
    dx, dy = (float(v) for v in p.com_offset)
    chassis_iz = float(model.body_inertia[1][2])
    others = M[5, 5] - chassis_iz - p.mass * (dx * dx + dy * dy)
    iz = p.yaw_inertia - others
    if iz <= 0.0:
        raise ModelError(
            f"{where}: field 'dynamics.yaw_inertia': {p.yaw_inertia} kg m^2 is less than the "
            f"wheels alone give about the centre of mass ({others:.4g} kg m^2); raise it")
    xml = generate_mjcf(robot, contact, floor_friction, chassis_yaw_inertia=iz)
    return _compile(xml, where), xml


def build_model(robot: Robot, floor_friction: float | None = None) -> MujocoModel:
    """The compiled, settled MuJoCo model of ``robot`` (cached per robot, held by the cache
    so that a new robot never gets a dead one's, and friction).

    Raises
    ------
    ModelError
        No ``[dynamics]`` section, a user MJCF file that does not match or whose contacts
        the plant cannot read (module docstring), or parameters MuJoCo cannot simulate.
    """
    def build() -> MujocoModel:
        with mujoco_warnings():
            return _build(robot, floor_friction)

    return _MODELS.get((robot,), (robot.source, floor_friction), build)


def _build(robot: Robot, floor_friction: float | None) -> MujocoModel:
    """:func:`build_model` without the cache."""
    robot.require_dynamics()
    contact = robot.contact or ContactParams()
    where = robot.source
    if contact.mjcf is not None:
        model, xml = _user_model(contact.mjcf, where)
        source = str(contact.mjcf)
        rollers: tuple[RollerGeometry, ...] = ()
    else:
        model, xml = _generated_model(robot, contact, floor_friction, where)
        source = "generated"
        rollers = tuple(roller_geometry(w.radius, w.gamma, n) for w, n in
                        zip(robot.wheels, contact.rollers_per_wheel(robot.n_wheels), strict=True))
    dofs, qpos, free_qpos, free_dof, chassis, geom_wheel = _locate(model, robot, contact, where)
    if contact.mjcf is not None:
        _check_user_condim(model, geom_wheel, contact.mjcf, where)
    wheel_mu = _wheel_friction(model, geom_wheel, chassis, where)
    spec = (_mujoco().MjSpec.from_file(str(contact.mjcf)) if contact.mjcf is not None
            else _mujoco().MjSpec.from_string(xml))
    model, sensors = _with_contact_sensors(spec, model, dofs, geom_wheel, where)
    settled = _settle(model, free_qpos, where)
    wheel_geoms = np.flatnonzero(geom_wheel >= 0)
    floor = [g for g in range(model.ngeom) if geom_wheel[g] < 0]
    mu_w = float(np.max(model.geom_friction[wheel_geoms, 0]))
    mu_f = float(np.max(model.geom_friction[floor, 0])) if floor else mu_w
    return MujocoModel(model=model, xml=xml, source=source, wheel_dofs=dofs, wheel_qpos=qpos,
                       free_qpos=free_qpos, free_dof=free_dof, chassis_body=chassis,
                       geom_wheel=geom_wheel, rollers=rollers, settled=settled,
                       mu=max(mu_w, mu_f), contact_sensors=sensors, wheel_mu=wheel_mu)


def _wheel_friction(model: Any, geom_wheel: NDArray[np.int64], chassis: int,
                    where: str) -> Array:
    """The one friction coefficient of each wheel's contacts with the geoms outside the
    chassis's subtree that may collide with it (MuJoCo's mix: the geom of higher
    ``priority``, else the larger; a ``<pair>``'s own); a :class:`ModelError` for several."""
    robot_geoms = set(_subtree_geoms(model, chassis))
    others = [o for o in range(model.ngeom) if o not in robot_geoms]
    fr = model.geom_friction[:, 0]
    prio = model.geom_priority
    ct, ca = model.geom_contype, model.geom_conaffinity
    n = int(geom_wheel.max()) + 1
    found: list[set[float]] = [set() for _ in range(n)]
    for g in np.flatnonzero(geom_wheel >= 0).tolist():
        for o in others:
            if not (int(ct[g]) & int(ca[o]) or int(ct[o]) & int(ca[g])):
                continue
            mix = (fr[g] if prio[g] > prio[o] else fr[o] if prio[o] > prio[g]
                   else max(fr[g], fr[o]))
            found[int(geom_wheel[g])].add(float(mix))
    for p in range(model.npair):
        g1, g2 = int(model.pair_geom1[p]), int(model.pair_geom2[p])
        for g, o in ((g1, g2), (g2, g1)):
            if geom_wheel[g] >= 0 and geom_wheel[o] < 0:
                found[int(geom_wheel[g])].add(float(model.pair_friction[p][0]))
    out = np.empty(n)
    for h, values in enumerate(found):
        if len(values) > 1:
            raise ModelError(f"{where}: field 'contact.mjcf': wheel {h}'s geoms meet the floor "
                             f"and the robot's surroundings with the friction coefficients "
                             f"{sorted(values)}; the plant's traction ratio needs one per "
                             "wheel: give the wheel's geoms (or their pairs) one friction")
        out[h] = values.pop() if values else float(fr[geom_wheel == h].max())
    return out


def _with_contact_sensors(spec: Any, model: Any, dofs: NDArray[np.int64],
                          geom_wheel: NDArray[np.int64], where: str
                          ) -> tuple[Any, NDArray[np.int64]]:
    """``model`` compiled again from ``spec`` with one contact sensor per wheel, and per
    wheel its ``sensordata`` address and contact count: four per geom and one more, which
    the plant refuses to see filled (it may have dropped some)."""
    mj = _mujoco()
    F = mj.mjtConDataField
    data = (1 << int(F.mjCONDATA_FORCE)) | (1 << int(F.mjCONDATA_NORMAL)) | (
        1 << int(F.mjCONDATA_TANGENT))
    slots = []
    for h, dof in enumerate(dofs.tolist()):
        body = spec.bodies[int(model.dof_bodyid[dof])]
        if not body.name:
            body.name = f"qpguide_wheel{h}"
        count = 4 * int(np.count_nonzero(geom_wheel == h)) + 1
        sensor = spec.add_sensor()
        sensor.name = f"qpguide_wheel{h}_contacts"
        sensor.type = mj.mjtSensor.mjSENS_CONTACT
        sensor.objtype = mj.mjtObj.mjOBJ_XBODY  # the body's subtree
        sensor.objname = body.name
        sensor.intprm[0] = data
        sensor.intprm[1] = 0  # no reduction: every contact, in MuJoCo's order
        sensor.intprm[2] = count
        slots.append(count)
    try:
        compiled = spec.compile()
    except ValueError as exc:
        raise ModelError(f"{where}: MuJoCo refused the model with its contact sensors: "
                         f"{exc}") from None
    # A model that switches its sensors off would read no contact force: the contact
    # sensors compute from the step's constraint forces and change nothing in the physics.
    compiled.opt.disableflags &= ~int(mj.mjtDisableBit.mjDSBL_SENSOR)
    ids = [mj.mj_name2id(compiled, mj.mjtObj.mjOBJ_SENSOR, f"qpguide_wheel{h}_contacts")
           for h in range(len(slots))]
    adr = [int(compiled.sensor_adr[i]) for i in ids]
    for h, n in enumerate(slots):
        if int(compiled.sensor_dim[ids[h]]) != CONTACT_SLOT * n:
            raise ModelError(f"{where}: MuJoCo {mj.__version__} lays out contact sensors "
                             f"otherwise than the plant reads them (wheel {h}: "
                             f"{int(compiled.sensor_dim[ids[h]])} values)")
    return compiled, np.array([[a, n] for a, n in zip(adr, slots, strict=True)], dtype=np.int64)
