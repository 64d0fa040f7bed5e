"""``qpguide schema``: the JSON Schema and the reference of each file kind, made from the
tables that validate the files (:mod:`qpguide.schema`)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from pydantic import BaseModel

from qpguide.design.schema import DesignSection
from qpguide.errors import OptionError
from qpguide.robot.loader import ModelFile
from qpguide.schema import json_schema, reference_markdown
from qpguide.studies.schema import StudyFile

__all__ = ["KINDS", "file_schema", "reference", "reference_tables", "reference_page",
           "add_schema_parser", "schema_command"]

KINDS: dict[str, tuple[type[BaseModel], str]] = {
    "model": (ModelFile, "Robot model file"),
    "study": (StudyFile, "Study file"),
    "design": (DesignSection, "The [design] section of a study file"),
}
"""File kind -> (top table, title)."""


def file_schema(kind: str) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of ``kind`` (the study's holds the design's)."""
    model, title = KINDS[kind]
    out = json_schema(model, f"qpguide: {title}")
    if kind == "study":
        design = json_schema(DesignSection, KINDS["design"][1])
        defs = design.pop("$defs", {})
        assert not set(defs) & set(out["$defs"]), "a table name is used by both schemas"
        out["$defs"].update(defs)
        design.pop("$schema")
        out["properties"]["design"] = {**design, "description": DESIGN_NOTE}
    return out


DESIGN_NOTE = "a controller design for 'qpguide tune'"


def reference(kind: str, title: bool = True) -> str:
    """The Markdown reference of ``kind`` (:func:`reference_markdown`)."""
    model, name = KINDS[kind]
    return reference_markdown(model, name if title else "", "design" if kind == "design" else "")


def reference_tables(kind: str) -> str:
    """:func:`reference` without its heading (the documentation's file-format page)."""
    return reference(kind, title=False)


PAGE_INTRO = """# File formats: robot models and studies

Generated from the schemas that validate the files (`qpguide.schema`) by
`qpguide schema all --markdown`.

Model and study files are UTF-8 TOML. Lengths are in metres, times in seconds and angles
in degrees in the files (keys ending in `_deg`); every number has a plausible range, and a
value outside it, an unknown key (with the nearest allowed key) or a value of the wrong type
(booleans are `true` / `false`, not `"no"`) is refused with a message naming the file, the
field, the range and the fix. Paths are relative to the file that names them. The same
schemas are printed as JSON Schema (draft 2020-12) by `qpguide schema model|study|design`,
for editors that complete and check TOML files (Taplo / Even Better TOML: put
`#:schema ./study.schema.json` at the top of a study file).

A range `a..b` is closed; `(a, b]` excludes `a`; a key whose default is "none" may be left
out. The checks across keys (`duration` a whole number of `dt`, labels that exist, files
that are found, per-wheel arrays of N values, a samples reference covering the study's
`duration`) are made when the file is loaded.
"""


def reference_page() -> str:
    """The reference of every file kind, as one page (``qpguide schema all --markdown``)."""
    return "\n".join([PAGE_INTRO, *(reference(k) for k in KINDS)])


def add_schema_parser(sub: Any) -> None:
    s = sub.add_parser(
        "schema", help="print the JSON Schema of model, study or design files",
        description="Print the JSON Schema (draft 2020-12) of a file kind: 'model' (robot "
                    "model files), 'study' (study files, the [design] section included) or "
                    "'design' (the [design] section alone). The schema is the one qpguide "
                    "validates the files with: keys, types, units, ranges, defaults and "
                    "descriptions. Editors that read JSON Schema complete and check TOML "
                    "files with it, e.g. Taplo / Even Better TOML: save it with 'qpguide "
                    "schema study > study.schema.json' and put the line '#:schema "
                    "./study.schema.json' at the top of a study file, or associate it with "
                    "studies/*.toml in .taplo.toml. Checks across keys (dt divides "
                    "duration, labels exist, files are found) are made by qpguide only.",
        epilog="Examples: qpguide schema study > study.schema.json; qpguide schema model "
               "--markdown (the reference tables of the model file).")
    s.add_argument("kind", choices=(*KINDS, "all"),
                   help="the file kind ('all': with --markdown, the whole reference page)")
    s.add_argument("--markdown", action="store_true",
                   help="print the reference of the file kind as Markdown tables (key, type, "
                        "unit, range, default, description) instead of the JSON Schema")


def schema_command(args: argparse.Namespace) -> int:
    if args.kind == "all":
        if not args.markdown:
            raise OptionError("qpguide schema all: give --markdown (there is one JSON Schema "
                              "per file kind: model, study or design)")
        print(reference_page(), end="")
    elif args.markdown:
        print(reference(args.kind))
    else:
        print(json.dumps(file_schema(args.kind), indent=2))
    return 0
