"""Sweeps of a plant option: the study's plant entries that differ in one number only.

A study states a sweep by listing plant entries that are the same but for one
option, e.g. ``start_delay`` = 0, 0.1, ..., 0.6 s on otherwise identical
dynamic plants. :func:`plant_sweeps` finds them in the study as run, with no
declaration of its own, and :func:`sweep_findings` states what the metrics
table shows along each: how much the position error grows after the start
(``growth_e_r``) and whether both errors still settle.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from qpguide.reporting.style import variant_name
from qpguide.reporting.tables import group_rows, variant

__all__ = ["Sweep", "SweepLine", "plant_sweeps", "sweep_lines", "sweep_findings",
           "ZERO_DEFAULT", "OPTION_UNITS"]

Row = dict[str, Any]

ZERO_DEFAULT = frozenset({"start_delay", "actuation_delay", "delay", "camera_delay"})
"""Options whose default is 0: an entry without them sits at 0 on their sweep."""

OPTION_UNITS = {"start_delay": "s", "actuation_delay": "s", "delay": "s", "camera_delay": "s",
                "camera_rate": "Hz", "lowlevel_rate": "Hz",
                "lowlevel_options.bandwidth": "rad/s"}
"""Units of the plant options a sweep is drawn along (others are shown bare)."""

_NOT_OPTIONS = frozenset({"name", "controllers"})
GROWTH_SEEN = 0.01
"""Position-error growth [m] counted as an early growth like the paper's (1 cm)."""


@dataclass(frozen=True)
class Sweep:
    """Plant entries equal in every option but ``option``.

    Attributes
    ----------
    option : str
        Dotted option name, e.g. ``"start_delay"`` or ``"lowlevel_options.bandwidth"``.
    plants : tuple of (str, float)
        ``(plant label, option value)``, by increasing value.
    fixed : str
        What the entries share, e.g. ``"dynamic, pid, camera_rate=30"``.
    """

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
    """The sweeps in a study's ``plants`` list (the study file as run).

    A sweep is a set of at least three plant entries whose options are equal
    except one number; an entry without that option counts as 0 for the
    options of :data:`ZERO_DEFAULT`.
    """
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
            rest = tuple(sorted((k, repr(v)) for k, v in f.items() if k != key))
            groups.setdefault(rest, []).append((label, value))
        for rest, members in groups.items():
            if len({v for _, v in members}) < 3:
                continue
            fixed = ", ".join(v.strip("'") if k in ("plant", "lowlevel") else f"{k}={v}"
                              for k, v in rest)
            out.append(Sweep(key, tuple(sorted(members, key=lambda m: m[1])), fixed))
    return out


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
                settle_heading=tuple(float(r["settle_heading"]) for r in vs)))
    return out


def _span(values: Sequence[float], scale: float, unit: str) -> str:
    lo, hi = min(values) * scale, max(values) * scale
    return f"{lo:.3g} {unit}" if math.isclose(lo, hi) else f"{lo:.3g}-{hi:.3g} {unit}"


def _line_sentence(sweep: Sweep, line: SweepLine) -> str:
    ok = line.settled()
    grown = [x for x, g, s in zip(line.x, line.growth_e_r, ok, strict=True)
             if g >= GROWTH_SEEN and s]
    unit = OPTION_UNITS.get(sweep.option, "")
    s = (f"{line.name}: over {sweep.option} = {_span(line.x, 1, unit).strip()}, the position error "
         f"grows by {_span(line.growth_e_r, 1e3, 'mm')} after the start; both errors settle "
         f"in {sum(ok)} of {len(ok)} runs")
    if not all(ok):
        never = [x for x, k in zip(line.x, ok, strict=True) if not k]
        s += f" (not both at {sweep.option} = {', '.join(f'{x:g}' for x in never)})"
    if grown:
        s += (f"; a growth of at least {GROWTH_SEEN * 100:g} cm with both errors settling "
              f"at {', '.join(f'{x:g}' for x in grown)}")
    return s + "."


def sweep_findings(study: Mapping[str, Any], rows: Sequence[Row]) -> list[str]:
    """Sentences on every sweep, then which swept options reproduce an early growth.

    An option *reproduces* the early growth when some run along it grows the
    position error by at least :data:`GROWTH_SEEN` and still settles both
    errors; one that grows it only in runs that do not settle is named apart.
    """
    out: list[str] = []
    reproduces: dict[str, list[float]] = {}
    only_unsettled: dict[str, list[float]] = {}
    for sweep in plant_sweeps(study):
        for line in sweep_lines(sweep, rows):
            out.append(_line_sentence(sweep, line))
            for x, g, ok in zip(line.x, line.growth_e_r, line.settled(), strict=True):
                if g >= GROWTH_SEEN:
                    (reproduces if ok else only_unsettled).setdefault(sweep.option,
                                                                      []).append(x)
    if not out:
        return out
    if reproduces:
        out.insert(0, "Early growth of the position error (at least "
                   f"{GROWTH_SEEN * 100:g} cm) with both errors settling is reproduced by: "
                   + "; ".join(f"{k} (from {min(v):g})" for k, v in reproduces.items()) + ".")
    else:
        out.insert(0, f"No swept option grows the position error by {GROWTH_SEEN * 100:g} cm "
                   "in a run where both errors settle.")
    apart = {k: v for k, v in only_unsettled.items() if k not in reproduces}
    if apart:
        out.insert(1, "Grows it only in runs where an error does not settle: "
                   + "; ".join(f"{k} (from {min(v):g})" for k, v in apart.items()) + ".")
    return out
