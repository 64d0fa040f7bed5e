"""The appendix: the study as run, the ``qpguide check-model`` text of every robot and
the provenance of the results."""

from __future__ import annotations

import json
import math
import os
import shlex
import textwrap
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from qpguide.analysis.model_check import describe_model
from qpguide.reporting import tables as tb
from qpguide.reporting.layout import footer, page
from qpguide.reporting.results import Results
from qpguide.reporting.style import variant_name

__all__ = ["setup_pages", "model_pages", "provenance_page", "provenance_items", "METHOD"]

METHOD = ("Method: G. Indiveri, 'Swedish Wheeled Omnidirectional Mobile Robots: Kinematics "
          "Analysis and Control', IEEE T-RO 25(1), 2009; qpguide's conventions and the "
          "equations with the paper's numbers: docs/method.md.")

LINES_PER_PAGE = 62
"""Monospace lines of one appendix page."""


def _text_pages(res: Results, title: str, lines: Sequence[str], label: str,
                width: int = 175) -> Iterator[Figure]:
    wrapped: list[str] = []
    for line in lines:
        indent = len(line) - len(line.lstrip())
        wrapped += textwrap.wrap(line, width, subsequent_indent=" " * (indent + 2)) or [""]
    n = max(1, math.ceil(len(wrapped) / LINES_PER_PAGE))
    for p in range(n):
        fig = page(title + (f" ({p + 1}/{n})" if n > 1 else ""))
        fig.text(0.02, 0.93, "\n".join(wrapped[p * LINES_PER_PAGE:(p + 1) * LINES_PER_PAGE]),
                 fontsize=6.6, family="monospace", va="top")
        footer(fig, res, label)
        yield fig


def _json(v: Any) -> str:
    return json.dumps(v, sort_keys=False, default=list)


def _first_records(res: Results, key: Any) -> dict[Any, dict[str, Any]]:
    """One run record per value of ``key(row)`` (the first run that has it)."""
    return {k: res.record(str(rs[0]["run_id"])) for k, rs in tb.group_rows(res.rows, key).items()}


MAX_LISTED_STARTS = 200
"""Start poses listed in Appendix A (a 10^4-run study lists the first ones and the count)."""

RUN_KEYS = frozenset({"robot", "robot_source", "controller", "priority", "dt",
                      "controller_options", "run_id", "label", "reference", "initial",
                      "plant_label", "fingerprint", "traction_peak", "traction_exceeded",
                      "traction_exceeded_fraction", "wheel_lift", "camera_fixes", "slip_peak",
                      "slip_rms", "peak_e_r_between", "peak_e_r_between_time",
                      "peak_e_phi_between", "peak_e_phi_between_time"})
"""Keys of a run's time-series ``meta`` that are not plant settings (or are results)."""


def _meta(res: Results, run_id: str) -> dict[str, Any]:
    """The ``meta`` of a run's time series: the options its law and plant ran with."""
    try:
        return dict(res.run(run_id).meta)
    except Exception:  # noqa: BLE001 - a missing series leaves the study's own description
        return {}


def setup_lines(res: Results) -> list[str]:
    """The study as run, as text lines (laws, plants, references, start poses, settings)."""
    s = res.study
    ptol, htol = res.tolerances
    gains = s.get("gains", {})
    lines = ["study file as run: <results folder>/study.toml; rerun: qpguide run STUDY.toml "
             "(the results folder keeps copies of the robot files in models/)",
             f"duration {s.get('duration')} s, guidance period dt {s.get('dt', 0.01)} s, "
             f"priorities {', '.join(s.get('priorities', []))}",
             f"gains Kr {gains.get('kr', 2.0)} 1/s, Kphi {gains.get('kphi', 2.0)} 1/s "
             "(eqs. (23)-(28))",
             f"settling tolerances: position {ptol:g} m, heading {htol:g} rad (an error has "
             "settled when it stays below its tolerance until the end of the run)", ""]
    lines.append("laws (label: controller, options as given in the study; 'ran with': every "
                 "option as the law described itself in the run)")
    for (label, prio), rec in _first_records(res, tb.variant).items():
        given = rec.get("controller_options", {})
        lines.append(f"  {variant_name(label, prio)}: {rec.get('controller')}"
                     + (f", options {_json(given)}" if given else ""))
        desc = _meta(res, str(rec.get("run_id"))).get("controller_options")
        if desc:
            lines.append(f"    ran with: {_json(desc)}")
    lines += ["", "plants (name: type, low-level loop, options as given; 'ran with': every "
              "setting of the run, PID gains per wheel included, designed on the run's "
              "'motor' model: Appendix B gives them, and those of the other motor model)"]
    for plant, rec in _first_records(res, lambda r: r["plant"]).items():
        spec = rec.get("plant_spec", {})
        lines.append(f"  {plant}: {spec.get('plant', rec.get('plant_type'))}"
                     + (f", low level {spec['lowlevel']}" if spec.get("lowlevel") else "")
                     + (f", options {_json(spec.get('options'))}" if spec.get("options")
                        else ""))
        meta = _meta(res, str(rec.get("run_id")))
        desc = {k: v for k, v in meta.items() if k not in RUN_KEYS}
        if desc:
            lines.append(f"    ran with: {_json(desc)}")
    res.forget()
    lines += ["", "references"]
    for ref, rec in _first_records(res, lambda r: r["reference"]).items():
        lines.append(f"  {ref}: {_json(rec.get('reference_spec', {}))}")
    poses = _first_records(res, lambda r: (r["robot"], r["initial"]))
    lines += ["", f"start poses (x [m], y [m], phi [deg]; {len(poses)} "
              f"robot-start pair{'s' if len(poses) != 1 else ''})"]
    rand = s.get("random_initial")
    if rand:
        lines.append(f"  random starts drawn by the study: {_json(rand)}")
    cells = []
    for (robot, init), rec in list(poses.items())[:MAX_LISTED_STARTS]:
        x, y, phi = rec.get("pose0", (math.nan,) * 3)
        robot_txt = f"{robot} " if len(res.robots()) > 1 else ""
        cells.append(f"{robot_txt}{init}: ({x:+.4f}, {y:+.4f}, {math.degrees(phi):+8.3f})")
    width = max((len(c) for c in cells), default=0) + 3
    per_line = max(1, 170 // max(width, 1))
    for i in range(0, len(cells), per_line):
        lines.append("  " + "".join(c.ljust(width) for c in cells[i:i + per_line]))
    if len(poses) > MAX_LISTED_STARTS:
        lines.append(f"  ... and {len(poses) - MAX_LISTED_STARTS} more: every run's record "
                     "(runs/) holds its pose0, and the seeded draw above reproduces them")
    return lines


def setup_pages(res: Results) -> Iterator[Figure]:
    """Appendix A: the study as run (laws and plants with every option they ran with,
    references, start poses, gains, tolerances, period and duration)."""
    yield from _text_pages(res, "Appendix A: the study as run (laws, plants, references, "
                           "start poses)", setup_lines(res), "appendix: study")


def model_pages(res: Results) -> Iterator[Figure]:
    """Appendix B: per robot, the full model check (dynamics, PID, computed torque, contact)."""
    for name in res.robots():
        text = describe_model(res.robot(name))
        lines = [f"the same text: qpguide {res.check_model_command(name)}", "",
                 *text.splitlines()]
        yield from _text_pages(res, f"Appendix B: robot '{name}' -- geometry, Lemma 1, "
                               "dynamics, low-level loops, traction, contact", lines,
                               f"appendix: robot {name}")


def provenance_items(res: Results) -> list[tuple[str, str]]:
    """``(key, value)`` lines: versions, code revision, date, machine, seed, and the
    invocations that computed the runs (``timing.json``)."""
    env = res.environment
    vers = env.get("versions", {})
    mach = env.get("machine", {})
    timing = res.timing
    items = [
        ("computed", res.provenance),
        ("git revision", str(env.get("git_revision", "unknown"))),
        ("versions", ", ".join(f"{k} {v}" for k, v in vers.items())),
        ("machine", f"{mach.get('cpu', '?')}, {mach.get('cores', '?')} cores, "
                    f"{mach.get('system', '')}"),
        ("seed", str(env.get("seed"))),
    ]
    groups = env.get("provenance", {}).get("groups", []) if isinstance(
        env.get("provenance"), dict) else []
    for g in groups if len(groups) > 1 else []:
        items.append(("revision", f"{g.get('runs')} runs at {g.get('git_revision')}"
                      f"{' (uncommitted changes)' if g.get('dirty') else ''}, "
                      f"{g.get('first')} to {g.get('last')}"))
    invocations = timing.get("invocations") if timing else None
    for t in invocations if isinstance(invocations, list) else [timing] if timing else []:
        items.append(("computed by", f"{_no_machine_paths(t.get('command'))} on "
                      f"{t.get('date', '?')}: {t.get('executed')} runs executed, "
                      f"{t.get('skipped')} reused, {t.get('executor')} executor, "
                      f"{t.get('jobs')} jobs, {t.get('wall_time', math.nan):.1f} s wall"))
    return items


def _no_machine_paths(command: object) -> str:
    """The recorded command with each absolute path shown as ``.../NAME``: a report is read
    on other machines, and where the files lay on this one tells them nothing."""
    if not isinstance(command, str):
        return "an earlier qpguide"
    try:
        words = shlex.split(command)
    except ValueError:
        return command
    return shlex.join(f".../{Path(w).name}" if os.path.isabs(w) else w for w in words)


def provenance_page(res: Results) -> Figure:
    """Appendix C: where the results came from."""
    fig = page("Appendix C: provenance")
    y = 0.9
    for k, v in provenance_items(res):
        fig.text(0.03, y, k, fontsize=8, va="top", color="#333333")
        wrapped = textwrap.wrap(v, 120) or [""]
        fig.text(0.16, y, "\n".join(wrapped), fontsize=8, va="top", family="monospace")
        y -= 0.028 * len(wrapped) + 0.01
    fig.text(0.03, y - 0.03, "\n".join(textwrap.wrap(METHOD, 160)), fontsize=8, va="top")
    footer(fig, res, "appendix: provenance")
    return fig
