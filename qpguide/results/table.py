"""The metrics table: its columns and its CSV form, shared by the runner and the report.

One row per run (:data:`TABLE_COLUMNS`); floats are written with ``repr`` so the CSV
round-trips exactly.
"""

from __future__ import annotations

import csv
import io
import math
from typing import Any

from qpguide.metrics import RunMetrics, decided_order

__all__ = ["AXIS_COLUMNS", "METRIC_FIELDS", "FEASIBILITY_COLUMNS", "TABLE_COLUMNS",
           "STRING_COLUMNS", "to_csv", "arrow_schema", "parse_csv", "with_order"]

AXIS_COLUMNS = ("run_id", "robot", "reference", "initial", "initial_kind", "plant",
                "plant_type", "lowlevel", "feedback", "label", "controller", "priority")
METRIC_FIELDS: tuple[str, ...] = tuple(RunMetrics.__dataclass_fields__)
"""Columns of :class:`~qpguide.metrics.RunMetrics`, in order."""
FEASIBILITY_COLUMNS = ("position_load", "heading_load", "feasible")
TABLE_COLUMNS: tuple[str, ...] = (*AXIS_COLUMNS, "status", "error", *METRIC_FIELDS,
                                  *FEASIBILITY_COLUMNS, "wall_time", "n_warnings")
"""Columns of ``metrics.csv`` and ``metrics.parquet``: axes, status, metrics, the
feasibility of eqs. (36)-(37), wall time and number of warnings."""
STRING_COLUMNS = frozenset({*AXIS_COLUMNS, "status", "error", "first"})


def _cell(v: Any) -> Any:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return v


def to_csv(rows: list[dict[str, Any]]) -> str:
    """The table as CSV text."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(TABLE_COLUMNS), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _cell(r[k]) for k in TABLE_COLUMNS})
    return buf.getvalue()


def _parse(key: str, text: str) -> Any:
    if key in STRING_COLUMNS:
        return text
    if key == "feasible":
        return text == "true"
    if text == "":
        return math.nan
    v = float(text)
    if key in ("fallbacks", "n_warnings") and v.is_integer():
        return int(v)
    return v


def parse_csv(text: str) -> list[dict[str, Any]]:
    """Rows of the text of a ``metrics.csv``, with numbers as numbers; a ``ValueError``
    naming the line of a cut row or a cell that is not a number."""
    reader = csv.DictReader(io.StringIO(text, newline=""))
    rows = []
    for row in reader:
        if None in row or any(v is None for v in row.values()):
            raise ValueError(f"line {reader.line_num} has {len(row) - (None in row)} cells "
                             f"for the {len(reader.fieldnames or ())} columns of the header "
                             "(the table is cut or edited)")
        try:
            rows.append({k: _parse(k, v) for k, v in row.items()})
        except ValueError as exc:
            raise ValueError(f"line {reader.line_num}: {exc}") from None
    return rows


def arrow_schema(pa: Any) -> Any:
    """The Parquet schema (``pa``: ``pyarrow``); integers are float64 (NaN if failed)."""
    return pa.schema([
        pa.field(k, pa.string() if k in STRING_COLUMNS
                 else pa.bool_() if k == "feasible" else pa.float64())
        for k in TABLE_COLUMNS
    ])


def with_order(rows: list[dict[str, Any]], position_tol: float, heading_tol: float,
               margin: float) -> list[dict[str, Any]]:
    """The rows with ``"order"``, the convergence order each run tests
    (:func:`qpguide.metrics.decided_order`; ``""`` if failed), derived, not stored."""
    out = []
    for r in rows:
        if r.get("status") != "ok":
            out.append({**r, "order": ""})
            continue
        e_r0 = float(r["peak_e_r"]) - float(r["growth_e_r"])
        e_phi0 = float(r["peak_e_phi"]) - float(r["growth_e_phi"])
        out.append({**r, "order": decided_order(str(r["first"]), e_r0, e_phi0, position_tol,
                                                heading_tol, margin)})
    return out
