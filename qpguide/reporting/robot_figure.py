"""The robot page's figures: the drawing, the velocity polytope, top speed against direction."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from matplotlib.patches import Polygon
from matplotlib.projections.polar import PolarAxes

from qpguide.reporting.style import QDOT_MAX
from qpguide.robot.analysis import top_speed, translational_polygon
from qpguide.robot.model import Robot

__all__ = ["draw_robot", "draw_polytope", "draw_top_speed"]


def _chassis(points: np.ndarray, pad: float) -> np.ndarray:
    """Wheel centres sorted by angle, pushed outwards by ``pad`` [m]."""
    ang = np.arctan2(points[:, 1], points[:, 0])
    p = points[np.argsort(ang)]
    r = np.hypot(p[:, 0], p[:, 1])
    scale = (r + pad) / np.where(r > 0, r, 1.0)
    return p * scale[:, None]


def _data_box(ax: Axes, artist: Artist) -> tuple[float, float, float, float]:
    """``(x0, y0, x1, y1)`` of a drawn artist's extent in data coordinates."""
    bb = artist.get_window_extent().transformed(ax.transData.inverted())
    return (bb.x0, bb.y0, bb.x1, bb.y1)


def _fit(ax: Axes, content: tuple[float, float, float, float], labels: list[Artist],
         legend: Artist | None, pad: float) -> None:
    """Equal-aspect limits that hold ``content`` and every label, with room for the legend.

    Labels are measured in the drawn axes, whose scale depends on the limits, so
    the limits are refined a few times; the legend (lower left) gets a band of its
    own height below everything else, so that it hides no part of the drawing.
    """
    x0, y0, x1, y1 = content
    ax.set_xlim(x0 - pad, x1 + pad)
    ax.set_ylim(y0 - pad, y1 + pad)
    ax.apply_aspect()
    for _ in range(4):
        boxes = [_data_box(ax, t) for t in labels]
        bx0 = min([x0, *(b[0] for b in boxes)]) - pad
        bx1 = max([x1, *(b[2] for b in boxes)]) + pad
        by0 = min([y0, *(b[1] for b in boxes)]) - pad
        by1 = max([y1, *(b[3] for b in boxes)]) + pad
        if legend is not None:
            lb = _data_box(ax, legend)
            by0 -= (lb[3] - lb[1]) + pad
        # only ever grow: a label measured at tighter limits is at least as large
        (cx0, cx1), (cy0, cy1) = ax.get_xlim(), ax.get_ylim()
        ax.set_xlim(min(bx0, cx0), max(bx1, cx1))
        ax.set_ylim(min(by0, cy0), max(by1, cy1))
        ax.apply_aspect()


def draw_robot(ax: Axes, robot: Robot) -> None:
    """Chassis, wheels, hub axes, roller directions and the reference point ``c``.

    Each wheel is drawn in its plane (rim-velocity direction ``u_h = n_h x k``)
    with its diameter ``2 rho_h`` to scale; the hub axis ``n_h`` as a dash-dot
    line; the roller rolling direction ``u_gh = R(gamma_h) n_h`` as a green
    arrow (the direction of free, passive motion). Wheels are numbered 1..N, in
    the order of the model file, as on every other page. The limits are fitted
    to the drawing and its labels, which therefore never cross the frame.
    """
    pos = np.array([w.position for w in robot.wheels])
    reach = float(np.max(np.hypot(pos[:, 0], pos[:, 1])))
    rho = max(w.radius for w in robot.wheels)
    chassis = _chassis(pos, 0.6 * rho)
    ax.add_patch(Polygon(chassis, closed=True, facecolor="#dde5ee", edgecolor="#556677",
                         linewidth=1.0, zorder=1))
    arrow = 0.32 * reach
    labels: list[Artist] = []
    for h, w in enumerate(robot.wheels):
        a, g = w.hub_axis, w.gamma
        n = np.array([math.cos(a), math.sin(a)])
        u = np.array([n[1], -n[0]])
        b = np.array(w.position)
        half_len, half_w = w.radius, 0.35 * w.radius
        corners = np.array([b + su * half_len * u + sn * half_w * n
                            for su, sn in ((1, 1), (1, -1), (-1, -1), (-1, 1))])
        ax.add_patch(Polygon(corners, closed=True, facecolor="#333333", edgecolor="black",
                             zorder=3))
        hub = np.vstack([b - 1.4 * arrow * n, b + 1.4 * arrow * n])
        ax.plot(hub[:, 0], hub[:, 1], color="#7f7f7f", linestyle="-.", linewidth=0.9, zorder=2)
        ug = np.array([math.cos(a + g), math.sin(a + g)])
        tip_g, tip_u, base = tuple(b + arrow * ug), tuple(b + arrow * u), (b[0], b[1])
        ax.annotate("", xy=tip_g, xytext=base,
                    arrowprops={"arrowstyle": "-|>", "color": "#2ca02c", "linewidth": 1.4},
                    zorder=4)
        ax.annotate("", xy=tip_u, xytext=base,
                    arrowprops={"arrowstyle": "-|>", "color": "#1f77b4", "linewidth": 1.2},
                    zorder=4)
        rb = float(np.hypot(b[0], b[1]))
        out = b / rb if rb > 0 else n
        # beyond the hub axis and the arrows, aligned so that the text extends outwards
        tx, ty = b + (1.4 * arrow + 0.08 * reach) * out
        ha = "left" if out[0] > 0.35 else "right" if out[0] < -0.35 else "center"
        va = "bottom" if out[1] > 0.35 else "top" if out[1] < -0.35 else "center"
        labels.append(ax.text(tx, ty, f"wheel {h + 1}\n$\\gamma_{{{h + 1}}} = "
                              f"{w.gamma_deg:g}^\\circ$", fontsize=6.5, ha=ha, va=va,
                              zorder=5, linespacing=1.3))
    ax.plot([0.0], [0.0], marker="o", color="#d62728", markersize=5, zorder=6)
    ax.annotate("", xy=(0.45 * reach, 0.0), xytext=(0.0, 0.0),
                arrowprops={"arrowstyle": "->", "color": "#d62728"}, zorder=6)
    ax.annotate("", xy=(0.0, 0.45 * reach), xytext=(0.0, 0.0),
                arrowprops={"arrowstyle": "->", "color": "#d62728"}, zorder=6)
    ax.text(0.47 * reach, 0.0, "$x_b$", color="#d62728", va="center", fontsize=8)
    ax.text(0.0, 0.47 * reach, "$y_b$", color="#d62728", ha="center", va="bottom", fontsize=8)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("body $x$ [m]")
    ax.set_ylabel("body $y$ [m]")
    ax.set_title(f"{robot.name}: {robot.n_wheels} wheels, reference point $c$ (red)")
    leg = ax.legend(handles=[
        Line2D([], [], color="#333333", linewidth=4, label="wheel (diameter to scale)"),
        Line2D([], [], color="#7f7f7f", linestyle="-.", label="hub axis $n_h$"),
        Line2D([], [], color="#1f77b4", label="rim velocity $u_h$ (positive wheel speed)"),
        Line2D([], [], color="#2ca02c", label="roller rolling direction $u_{gh}$"),
    ], loc="lower left", fontsize=6.5, framealpha=0.9)
    ends = np.vstack([pos + s * 1.4 * arrow * np.array([[math.cos(w.hub_axis),
                                                          math.sin(w.hub_axis)]
                                                         for w in robot.wheels])
                      for s in (-1.0, 1.0)] + [chassis])
    lim = float(np.max(np.abs(ends))) + rho
    _fit(ax, (-lim, -lim, lim, lim), labels, leg, 0.04 * reach)


def draw_polytope(ax: Axes, robot: Robot, speeds: list[tuple[str, float]]) -> None:
    """Feasible ``(vx, vy)`` at zero yaw rate under the wheel limits, body frame.

    ``speeds`` are ``(label, |rdot_d| [m/s])`` of the references, drawn as
    circles: where a circle leaves the polygon the feed-forward alone can
    saturate some wheel.
    """
    poly = translational_polygon(robot.Jl, robot.qdot_max)
    closed = np.vstack([poly, poly[:1]])
    ax.fill(closed[:, 0], closed[:, 1], color="#1f77b4", alpha=0.15)
    ax.plot(closed[:, 0], closed[:, 1], color="#1f77b4",
            label=f"$|\\dot q_j| \\leq$ {QDOT_MAX}, every wheel $j$")
    half = closed * 0.5
    ax.plot(half[:, 0], half[:, 1], color="#1f77b4", linestyle=":",
            label="half the limit, eqs. (36)-(37)")
    th = np.linspace(0.0, 2.0 * math.pi, 181)
    for i, (name, v) in enumerate(speeds):
        ax.plot(v * np.cos(th), v * np.sin(th), color=("#d62728", "#ff7f0e", "#9467bd")[i % 3],
                linestyle="--", linewidth=0.9,
                label=f"$|\\dot r_d|$ of '{name}' = {v:.3g} m/s")
    lim = 1.05 * max(float(np.max(np.abs(poly))), *(v for _, v in speeds))
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("$v_x$ [m/s] (body)")
    ax.set_ylabel("$v_y$ [m/s] (body)")
    ax.set_title("feasible velocities at zero yaw rate")
    leg = ax.legend(loc="lower left", fontsize=6.5, framealpha=0.9)
    _fit(ax, (-lim, -lim, lim, lim), [], leg, 0.02 * lim)


def draw_top_speed(ax: Axes, robot: Robot) -> None:
    """Top translational speed [m/s] against body-frame direction (on polar axes)."""
    th = np.linspace(0.0, 2.0 * math.pi, 721)
    v = top_speed(robot.Jl, robot.qdot_max, th)
    ax.plot(th, v, color="#1f77b4")
    ax.fill(th, v, color="#1f77b4", alpha=0.12)
    a = robot.analysis
    ax.plot([a.best_direction], [a.top_speed_best], marker="o", color="#2ca02c",
            label=f"best {a.top_speed_best:.3f} m/s")
    ax.plot([a.worst_direction], [a.top_speed_isotropic], marker="o", color="#d62728",
            label=f"worst {a.top_speed_isotropic:.3f} m/s")
    top = 1.1 * float(np.max(v))
    ax.set_ylim(0.0, top)
    if isinstance(ax, PolarAxes):
        ax.set_rticks([round(top / 3, 2), round(2 * top / 3, 2)])
        ax.set_rlabel_position(112.5)
    ax.set_title("top speed [m/s] against direction (body frame)", y=1.1)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), fontsize=6.5, ncol=2)
