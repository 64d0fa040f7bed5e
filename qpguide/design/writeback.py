"""A tuned design written back as a study file that runs it: the design's study with the
tuned gains and options, the tuned controller and priority alone, no ``[design]`` or
``[storage]``, robot paths relative to the new file, ``name`` = ``<study>_<label>_<priority>``.
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from qpguide.design.schema import GAINS, Problem
from qpguide.util.atomic import update_file

__all__ = ["tuned_study_text", "write_tuned_study", "dumps_toml"]


def _key(k: str) -> str:
    if k and all(c.isalnum() or c in "_-" for c in k):
        return k
    return json.dumps(k)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_key(str(k))} = {_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _is_table_list(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, Mapping) for x in v)


def _emit(table: Mapping[str, Any], prefix: str, lines: list[str]) -> None:
    subs = []
    for k, v in table.items():
        if isinstance(v, Mapping):
            subs.append((k, v, False))
        elif _is_table_list(v):
            subs.append((k, v, True))
        else:
            lines.append(f"{_key(str(k))} = {_value(v)}")
    for k, v, many in subs:
        name = f"{prefix}.{_key(str(k))}" if prefix else _key(str(k))
        for item in (v if many else [v]):
            lines.append("")
            lines.append(f"[[{name}]]" if many else f"[{name}]")
            _emit(item, name, lines)


def dumps_toml(data: Mapping[str, Any]) -> str:
    """TOML text of a table of strings, numbers, booleans, arrays and tables."""
    lines: list[str] = []
    _emit(data, "", lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def _robot_entry(entry: Any, source: Path, target: Path) -> Any:
    def rel(p: str) -> str:
        if Path(p).is_absolute():
            return p
        full = (source.parent / p).resolve()
        return Path(os.path.relpath(full, target.parent.resolve())).as_posix()

    if isinstance(entry, str):
        return rel(entry)
    return {**entry, "file": rel(str(entry["file"]))}


def tuned_study_text(text: str, source: Path, target: Path, problem: Problem,
                     values: Mapping[str, float]) -> str:
    """The study file text of ``problem`` at ``values``, to be written at ``target``."""
    data = tomllib.loads(text)
    data.pop("design", None)
    data.pop("storage", None)  # the tuned study keeps its series, for its report's plots
    data["name"] = f"{data['name']}_{problem.controller.label}_{problem.priority}"
    tuned = ", ".join(f"{k} = {v:g}" for k, v in values.items())
    data["description"] = (f"{data.get('description', '')} Tuned by 'qpguide tune' "
                           f"({problem.controller.label}, {problem.priority} priority): "
                           f"{tuned}.").strip()
    robots = data["robots"]
    robots = robots if isinstance(robots, list) else [robots]
    data["robots"] = [_robot_entry(r, source, target) for r in robots]
    gains = dict(data.get("gains", {}))
    for k in GAINS:
        if k in values:
            gains[k] = float(values[k])
    data["gains"] = gains
    if problem.priority != "none":
        data["priorities"] = [problem.priority]
    by_name = {v.name: v for v in problem.variables}
    entries = data["controller"] if isinstance(data["controller"], list) else \
        [data["controller"]]
    kept = []
    for entry in entries:
        if entry.get("label", entry["name"]) != problem.controller.label:
            continue
        entry = dict(entry)
        entry.pop("priorities", None)
        options = dict(entry.get("options", {}))
        for k, v in values.items():
            if k not in GAINS:
                options[k] = by_name[k].option(v)
        if options:
            entry["options"] = options
        kept.append(entry)
    data["controller"] = kept
    plants = data.get("plants")
    if isinstance(plants, list):
        data["plants"] = [{k: v for k, v in p.items() if k != "controllers"}
                          if isinstance(p, Mapping) else p for p in plants
                          if not isinstance(p, Mapping) or "controllers" not in p
                          or problem.controller.label in p["controllers"]]
    head = (f"# Written by 'qpguide tune' from {source.name}: {problem.key} at its tuned "
            "values.\n")
    return head + dumps_toml(data)


def write_tuned_study(text: str, source: Path, target: Path, problem: Problem,
                      values: Mapping[str, float]) -> Path:
    """Write :func:`tuned_study_text` to ``target`` (atomically) and return it."""
    update_file(target, tuned_study_text(text, source, target, problem, values).encode())
    return target
