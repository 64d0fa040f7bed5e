"""Sweeps of a plant option (plant entries of the study that differ in one number only,
e.g. ``start_delay`` = 0, 0.1, ..., 0.6 s) and what the metrics show along each."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from qpguide.reporting.style import variant_name
from qpguide.reporting.tables import Row, group_rows, variant

__all__ = ["Sweep", "SweepLine", "plant_sweeps", "sweep_lines", "sweep_findings",
           "ZERO_DEFAULT", "OPTION_UNITS"]

ZERO_DEFAULT = frozenset({"start_delay", "actuation_delay", "delay", "camera_delay"})
"""Options whose default is 0: an entry without them sits at 0 on their sweep."""

OPTION_UNITS = {"start_delay": "s", "actuation_delay": "s", "delay": "s", "camera_delay": "s",
                "camera_rate": "Hz", "lowlevel_rate": "Hz",
                "lowlevel_options.bandwidth": "rad/s"}
"""Units of the plant options a sweep is drawn along (others are shown bare)."""

SWEEP_ORDER = ("start_delay", "actuation_delay", "lowlevel_options.bandwidth", "delay",
               "camera_delay")
"""Options drawn and stated first, in this order (the timing of the drive first)."""

_NOT_OPTIONS = frozenset({"name", "controllers"})
GROWTH_SEEN = 0.01
"""Position-error growth [m] counted as an early growth like the paper's (1 cm)."""


@dataclass(frozen=True)
class Sweep:
    """Plant entries equal in every option but the dotted ``option``: ``plants`` holds
    ``(plant label, option value)`` by increasing value, ``fixed`` the plant they share
    (``"dynamic pid"``; every shared option where two sweeps would read the same)."""

    option: str
    plants: tuple[tuple[str, float], ...]
    fixed: str

    @property
    def values(self) -> tuple[float, ...]:
        """The option's values, increasing."""
        return tuple(v for _, v in self.plants)


@dataclass(frozen=True)
class SweepLine:
    """One law and priority along a sweep, in one scenario: the metrics by option value."""

    name: str
    variant: tuple[str, str]
    x: tuple[float, ...]
    growth_e_r: tuple[float, ...]
    settle_position: tuple[float, ...]
    settle_heading: tuple[float, ...]
    first: tuple[str, ...]

    def settled(self) -> tuple[bool, ...]:
        """Per value: did both errors settle?"""
        return tuple(math.isfinite(p) and math.isfinite(h)
                     for p, h in zip(self.settle_position, self.settle_heading, strict=True))


def _flat(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in table.items():
        if not prefix and k in _NOT_OPTIONS:
            continue
        if isinstance(v, Mapping):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _number(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    return float(v)


def plant_sweeps(study: Mapping[str, Any]) -> list[Sweep]:
    """The sweeps in a study's ``plants`` list: at least three plant entries whose options
    are equal but one number (an entry without an option of :data:`ZERO_DEFAULT` sits
    at 0 on its sweep)."""
    tables = [t for t in study.get("plants", []) if isinstance(t, Mapping) and "name" in t]
    flats = {str(t["name"]): _flat(t) for t in tables}
    keys = sorted({k for f in flats.values() for k, v in f.items() if _number(v) is not None}
                  | {k for k in ZERO_DEFAULT if any("plant" in f for f in flats.values())})
    out: list[Sweep] = []
    for key in keys:
        groups: dict[tuple[tuple[str, str], ...], list[tuple[str, float]]] = {}
        for label, f in flats.items():
            value = _number(f.get(key, 0.0 if key in ZERO_DEFAULT else None))
            if value is None:
                continue
            # An option written as its zero default is the same entry as one that omits it.
            rest = tuple(sorted((k, repr(v)) for k, v in f.items()
                                if k != key and not (k in ZERO_DEFAULT and _number(v) == 0.0)))
            groups.setdefault(rest, []).append((label, value))
        for rest, members in groups.items():
            if len({v for _, v in members}) < 3:
                continue
            plant = dict(rest)
            fixed = " ".join(plant[k].strip("'") for k in ("plant", "lowlevel") if k in plant)
            out.append(Sweep(key, tuple(sorted(members, key=lambda m: m[1])), fixed))
    # Two sweeps of one option on the same plant differ in some other option: name them all.
    out.sort(key=lambda s: (SWEEP_ORDER.index(s.option) if s.option in SWEEP_ORDER
                            else len(SWEEP_ORDER), s.option))
    names = [(s.option, s.fixed) for s in out]
    return [s if names.count((s.option, s.fixed)) == 1 else
            Sweep(s.option, s.plants, _described(flats[s.plants[0][0]], s.option))
            for s in out]


def _described(flat: Mapping[str, Any], option: str) -> str:
    return ", ".join(f"{k}={v}" for k, v in sorted(flat.items()) if k != option)


def sweep_lines(sweep: Sweep, rows: Sequence[Row]) -> list[SweepLine]:
    """The lines of a sweep: one per law, priority and scenario (robot, reference, start)."""
    value = dict(sweep.plants)
    mine = [r for r in rows if r["plant"] in value and r["status"] == "ok"]
    scenarios = group_rows(mine, lambda r: (r["robot"], r["reference"], r["initial"]))
    several = len(scenarios) > 1
    out = []
    for scenario, rs in scenarios.items():
        for var, vs in group_rows(rs, variant).items():
            vs = sorted(vs, key=lambda r: value[r["plant"]])
            name = variant_name(*var) + (f", {'/'.join(scenario)}" if several else "")
            out.append(SweepLine(
                name=name, variant=var, x=tuple(value[r["plant"]] for r in vs),
                growth_e_r=tuple(float(r["growth_e_r"]) for r in vs),
                settle_position=tuple(float(r["settle_position"]) for r in vs),
                settle_heading=tuple(float(r["settle_heading"]) for r in vs),
                first=tuple(str(r["first"]) for r in vs)))
    return out


def _values(values: Sequence[float], unit: str) -> str:
    return ", ".join(f"{v:g}" for v in sorted(set(values))) + (f" {unit}" if unit else "")


def _line_sentence(sweep: Sweep, line: SweepLine) -> str:
    unit = OPTION_UNITS.get(sweep.option, "")
    ok = line.settled()
    lo, hi = min(line.growth_e_r) * 1e3, max(line.growth_e_r) * 1e3
    s = (f"{line.name}, {sweep.fixed}: {sweep.option} {min(line.x):g}-{max(line.x):g}"
         f"{' ' + unit if unit else ''}: e_r grows by {lo:.3g}-{hi:.3g} mm after the start; "
         f"both errors settle in {sum(ok)} of {len(ok)} runs")
    notes = []
    if not all(ok):
        notes.append(f"not at {_values([x for x, k in zip(line.x, ok, strict=True) if not k], '')}")
    prio = line.variant[1]
    swapped = [x for x, k, f in zip(line.x, ok, line.first, strict=True)
               if k and prio != "none" and f not in (prio, "tie")]
    if swapped:
        notes.append(f"the other task first at {_values(swapped, '')}")
    return s + (f" ({'; '.join(notes)})" if notes else "") + "."


def sweep_findings(study: Mapping[str, Any], rows: Sequence[Row]) -> list[str]:
    """Which swept options reproduce an early growth of the position error, then each line.

    An option *reproduces* it at a value where a run under position priority (any, if
    none has it) grows it by :data:`GROWTH_SEEN` or more and settles both errors, the
    high-priority one first, while another run of the line grows it by less.
    """
    sweeps = [(s, ls) for s in plant_sweeps(study) if (ls := sweep_lines(s, rows))]
    if not sweeps:
        return []
    lines = [ln for _, ls in sweeps for ln in ls]
    focus = "position" if any(ln.variant[1] == "position" for ln in lines) else None
    reproduces: dict[str, list[float]] = {}
    unsettled: dict[str, list[float]] = {}
    for sweep, ls in sweeps:
        for ln in ls:
            if ((focus is not None and ln.variant[1] != focus)
                    or min(ln.growth_e_r) >= GROWTH_SEEN):
                continue
            for x, g, ok, first in zip(ln.x, ln.growth_e_r, ln.settled(), ln.first,
                                       strict=True):
                if g >= GROWTH_SEEN:
                    kept = ok and first in (ln.variant[1], "tie")
                    (reproduces if kept else unsettled).setdefault(sweep.option, []).append(x)
    if reproduces:
        who = "Under position priority, an" if focus else "An"
        head = (f"{who} early growth of the position error (at least {GROWTH_SEEN * 100:g} cm "
                "where the nominal plant grows it by less) with both errors settling, the "
                "high-priority one first, is reproduced by "
                + "; ".join(f"{k} at {_values(v, OPTION_UNITS.get(k, ''))}"
                            for k, v in reproduces.items()) + ".")
    else:
        who = "Under position priority, no" if focus else "No"
        head = (f"{who} swept option grows the position error by {GROWTH_SEEN * 100:g} cm "
                "in a run where both errors settle, the high-priority one first.")
    out = [head]
    if unsettled:
        where = "; ".join(f"{k} = {_values(v, OPTION_UNITS.get(k, ''))}"
                          for k, v in unsettled.items())
        out.append(f"It grows by {GROWTH_SEEN * 100:g} cm or more, but an error then never "
                   f"settles or the other task settles first, at {where}.")
    order = sorted(((s, ln) for s, ls in sweeps for ln in ls),
                   key=lambda p: p[1].variant[1] != focus)
    return out + [_line_sentence(s, ln) for s, ln in order]
