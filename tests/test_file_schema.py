"""The file schemas: JSON Schema of every file kind, the reference tables, the new keys.

The JSON Schema printed by ``qpguide schema`` must accept every shipped file
and refuse a misspelt key; the Markdown reference must name every key the
loaders accept; the sampled and time-optimal references and the new plant
options are validated with messages naming the file, the field and the fix.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest

import qpguide.references
import qpguide.studies.schema
from qpguide.cli import main
from qpguide.cli.schema import KINDS, file_schema, reference, reference_tables
from qpguide.errors import StudyError
from qpguide.schema import _tables
from qpguide.studies.expand import expand
from qpguide.studies.schema import load_study
from tests.factories import INVALID, MODELS, ROOT, STUDIES, study_preamble


def _validator(kind: str) -> jsonschema.Draft202012Validator:
    schema = file_schema(kind)
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _toml(path: Path) -> dict[str, Any]:
    return tomllib.loads(path.read_text(encoding="utf-8"))


def test_the_cli_prints_a_draft_2020_12_schema_that_accepts_every_shipped_study() -> None:
    out = subprocess.run([sys.executable, "-m", "qpguide", "schema", "study"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    schema = json.loads(out)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    v = jsonschema.Draft202012Validator(schema)
    studies = sorted(STUDIES.glob("*.toml"))
    assert len(studies) >= 7
    for p in studies:
        errors = [e.message for e in v.iter_errors(_toml(p))]
        assert errors == [], f"{p.name}: {errors}"
    bad = _toml(STUDIES / "paper_fig4.toml")
    bad["durration"] = bad.pop("duration")
    messages = [e.message for e in v.iter_errors(bad)]
    assert any("durration" in m for m in messages) and any("'duration'" in m for m in messages)


def test_the_model_schema_accepts_every_shipped_model_and_refuses_misspelt_keys() -> None:
    v = _validator("model")
    for p in sorted(MODELS.glob("*.toml")):
        assert [e.message for e in v.iter_errors(_toml(p))] == [], p.name
    # models/invalid: the misspelt wheel key and the extra top key fail the schema too
    for name, key in (("unknown_key", "radious"), ("extra_top_key", "manufacturer")):
        messages = [e.message for e in v.iter_errors(_toml(INVALID / f"{name}.toml"))]
        assert messages and any(key in m for m in messages), messages
    data = _toml(MODELS / "volksbot.toml")
    data["dynamics"]["motor"]["gear_ratoi"] = 8.0
    assert not v.is_valid(data)
    data = _toml(MODELS / "volksbot.toml")
    data["wheel"][0]["radius"] = 5.0  # beyond 2 m
    assert not v.is_valid(data)


def test_the_design_schema_accepts_the_shipped_design_sections() -> None:
    v = _validator("design")
    sections = [d["design"] for p in sorted(STUDIES.glob("*.toml"))
                if "design" in (d := _toml(p))]
    assert sections
    for section in sections:
        assert [e.message for e in v.iter_errors(section)] == []
    bad = dict(sections[0], objectives="settle_position")
    assert any("objectives" in e.message for e in v.iter_errors(bad))
    # the study schema holds the same schema as its design property
    study = _validator("study")
    whole = _toml(STUDIES / "tune_paper.toml")
    whole["design"]["optimizer"] = {"method": "anneal"}
    assert not study.is_valid(whole)


def _keys(node: Any, prefix: str = "") -> Iterator[str]:
    """Every table key of a parsed TOML file, as ``<table>.<key>`` (arrays of tables: ``[]``)."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield f"{prefix}{k}"
            if isinstance(v, dict) and k not in ("set", "options", "lowlevel_options",
                                                 "variables", "points"):
                yield from _keys(v, f"{prefix}{k}.")
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                for x in v:
                    yield from _keys(x, f"{prefix}{k}.")


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_the_reference_names_every_key_the_loaders_accept(kind: str) -> None:
    text = reference(kind)
    model, _ = KINDS[kind]
    for key, table in _tables(model, ""):
        for name, f in table.model_fields.items():
            assert f"| `{f.alias or name}` |" in text, (kind, key, name)
    folder = MODELS if kind == "model" else STUDIES
    files = [_toml(p) for p in sorted(folder.glob("*.toml"))]
    if kind == "design":
        files = [d["design"] for d in files if "design" in d]
    for data in files:
        for key in _keys(data):
            if kind == "study" and key.startswith("design"):
                continue
            assert f"| `{key.rsplit('.', 1)[-1]}` |" in text, key


def test_the_reference_gives_units_ranges_and_defaults() -> None:
    text = reference("model")
    assert "| `radius` | number | m | 0.001..2 | required |" in text
    assert '| A | 0.001..10000 or `"inf"` | `inf` |' in text
    study = reference("study")
    assert "| `dt` | number | s | 0.0001..10 | `0.01` |" in study
    assert '### `[[reference]] type = "waypoints"`' in study


def test_schema_verb_help_and_output(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["schema", "design"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert "objective" in schema["required"] and schema["additionalProperties"] is False
    assert main(["schema", "model", "--markdown"]) == 0
    assert "### `[[wheel]]`" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["schema", "--help"])
    assert "Taplo" in capsys.readouterr().out


# ---------------------------------------------------------------- the new keys

def _study(tmp_path: Path, body: str, robots: str = "", top: str = "") -> Path:
    text = study_preamble("new_keys", duration=4.0) + top
    if robots:
        text = text.replace(f'robots = ["{(MODELS / "volksbot.toml").as_posix()}"]', robots)
    p = tmp_path / "s.toml"
    p.write_text(text + '[[controller]]\nname = "sigma"\n[[initial]]\nname = "a"\n'
                 'pose = [0.0, 0.0, 0.0]\n' + body, encoding="utf-8")
    return p


def _refused(path: Path, needles: list[str]) -> str:
    with pytest.raises(StudyError) as info:
        load_study(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: field '"), msg
    for n in needles:
        assert n in msg, msg
    return msg


class _Sampled:
    """Stands for the sampled reference: covers ``duration`` seconds."""

    def __init__(self, duration: float) -> None:
        self.duration = duration


@pytest.fixture()
def sampled(monkeypatch: pytest.MonkeyPatch) -> list[tuple[Any, ...]]:
    calls: list[tuple[Any, ...]] = []

    def from_samples(t: Any, x: Any, y: Any, phi: Any, *, hold_last: bool) -> _Sampled:
        calls.append((tuple(t), tuple(x), tuple(y), tuple(phi), hold_last))
        return _Sampled(t[-1] - t[0])

    def load_samples(path: Path, *, hold_last: bool) -> _Sampled:
        calls.append((path, hold_last))
        return _Sampled(10.0)

    monkeypatch.setattr(qpguide.references, "from_samples", from_samples, raising=False)
    monkeypatch.setattr(qpguide.references, "load_samples", load_samples, raising=False)
    return calls


INLINE = ('[[reference]]\nname = "s"\ntype = "samples"\nt = [0.0, 2.0, 5.0]\n'
          'x = [0.0, 1.0, 2.0]\ny = [0.0, 0.0, 1.0]\nphi_deg = [0.0, 90.0, 180.0]\n')


def test_inline_samples_are_built_in_radians(tmp_path: Path,
                                             sampled: list[tuple[Any, ...]]) -> None:
    study = load_study(_study(tmp_path, INLINE))
    t, x, y, phi, hold = sampled[-1]
    assert (t, x, y, hold) == ((0.0, 2.0, 5.0), (0.0, 1.0, 2.0), (0.0, 0.0, 1.0), False)
    np.testing.assert_allclose(phi, [0.0, math.pi / 2, math.pi])
    assert study.references[0].params["phi_deg"] == (0.0, 90.0, 180.0)


def test_a_samples_file_is_resolved_against_the_study(tmp_path: Path,
                                                      sampled: list[tuple[Any, ...]]) -> None:
    (tmp_path / "path.csv").write_text("t,x,y,phi\n0,0,0,0\n10,1,0,0\n")
    body = '[[reference]]\nname = "s"\ntype = "samples"\nfile = "path.csv"\n'
    study = load_study(_study(tmp_path, body))
    assert sampled[-1] == (tmp_path / "path.csv", False)
    assert study.references[0].params["file"] == str(tmp_path / "path.csv")
    _refused(_study(tmp_path, body.replace("path.csv", "none.csv")),
             ["field 'reference[0].file'", "not found", "relative to the study"])
    _refused(_study(tmp_path, body.replace("path.csv", "path.txt")),
             ["field 'reference[0].file'", "neither .csv nor .npz"])


@pytest.mark.parametrize("old, new, field, words", [
    ("t = [0.0, 2.0, 5.0]\n", 't = [0.0, 2.0, 5.0]\nfile = "a.csv"\n', "reference[0].file",
     ["exactly one of 'file' and the inline arrays"]),
    ("phi_deg = [0.0, 90.0, 180.0]\n", "", "reference[0].phi_deg", ["is missing"]),
    ("y = [0.0, 0.0, 1.0]", "y = [0.0, 1.0]", "reference[0].y", ["has 2 values, t has 3"]),
    ("x = [0.0, 1.0, 2.0]", 'x = [0.0, "1", 2.0]', "reference[0].x[1]", ["must be a number"]),
    ("phi_deg = [0.0, 90.0, 180.0]\n", 'phi_deg = [0.0, 90.0, 180.0]\nhold_last = "no"\n',
     "reference[0].hold_last", ["true or false"]),
    ("t = [0.0, 2.0, 5.0]\n", 't = [0.0, 2.0, 5.0]\nphi = [0.0, 1.0, 2.0]\n',
     "reference[0].phi", ["unknown key", "did you mean 'phi_deg'?"]),
])
def test_bad_samples_name_the_field(tmp_path: Path, sampled: list[tuple[Any, ...]], old: str,
                                    new: str, field: str, words: list[str]) -> None:
    assert old in INLINE
    _refused(_study(tmp_path, INLINE.replace(old, new)), [f"field '{field}'", *words])


def test_a_study_longer_than_its_samples_is_refused_unless_the_last_is_held(
        tmp_path: Path, sampled: list[tuple[Any, ...]]) -> None:
    short = INLINE.replace("t = [0.0, 2.0, 5.0]", "t = [0.0, 1.0, 3.0]")
    _refused(_study(tmp_path, short), ["field 'reference[0]'", "the inline samples cover 3 s",
                                       "duration is 4 s", "hold_last = true"])
    load_study(_study(tmp_path, short + "hold_last = true\n"))
    (tmp_path / "p.npz").write_bytes(b"")
    body = '[[reference]]\nname = "s"\ntype = "samples"\nfile = "p.npz"\n'
    load_study(_study(tmp_path, body))  # the file covers 10 s
    path = _study(tmp_path, body).read_text().replace("duration = 4.0", "duration = 12.0")
    (tmp_path / "s.toml").write_text(path)
    _refused(tmp_path / "s.toml", [str(tmp_path / "p.npz"), "cover 10 s", "duration is 12 s"])


WAYPOINTS = ('[[reference]]\nname = "w"\ntype = "waypoints"\n'
             'points = [[0.0, 0.0, 0.0], [1.0, 0.0, 90.0]]\n')


@pytest.fixture()
def planned(monkeypatch: pytest.MonkeyPatch) -> list[tuple[Any, ...]]:
    calls: list[tuple[Any, ...]] = []

    def time_optimal(robot: Any, waypoints: Any, **kw: Any) -> Any:
        calls.append((robot.name, tuple(waypoints), kw))
        return qpguide.references.constant_pose(waypoints[0][:2], waypoints[0][2])

    monkeypatch.setattr(qpguide.references, "time_optimal", time_optimal, raising=False)
    # References planned by the stand-in must not outlive the test.
    monkeypatch.setattr(qpguide.studies.schema, "_PLANNED", {})
    return calls


def test_waypoints_are_planned_per_robot(tmp_path: Path, planned: list[tuple[Any, ...]]) -> None:
    vb = (MODELS / "volksbot.toml").as_posix()
    robots = f'robots = ["{vb}", "{(MODELS / "robotino.toml").as_posix()}"]'
    study = load_study(_study(tmp_path, WAYPOINTS + "acceleration = 20.0\n", robots))
    assert [c[0] for c in planned] == ["volksbot", "robotino"]  # checked for each at load time
    _, points, kw = planned[0]
    assert points == ((0.0, 0.0, 0.0), (1.0, 0.0, math.pi / 2))
    assert kw == {"speed_fraction": 0.8, "acceleration": 20.0, "traction": False,
                  "hold_last": True}
    planned.clear()
    runs = expand(study)
    for run in runs:
        run.reference.build()
    assert {c[0] for c in planned} == {"volksbot", "robotino"}
    assert {(r.robot, r.reference.robot.name) for r in runs} == {  # type: ignore[union-attr]
        ("volksbot", "volksbot"), ("robotino", "robotino")}
    # an unbound reference of a study of several robots says how to bind it
    with pytest.raises(StudyError, match="planned for a robot"):
        study.references[0].build()


def test_waypoints_are_planned_once_per_robot_object(tmp_path: Path,
                                                     planned: list[tuple[Any, ...]]) -> None:
    """The runner builds a run's reference for the robot it holds: planned once, reused."""
    study = load_study(_study(tmp_path, WAYPOINTS))
    spec = study.references[0]
    robot, other = study.robots[0].load(), study.robots[0].load()
    planned.clear()
    first = spec.build(robot)
    assert spec.build(robot) is first and len(planned) == 1
    assert spec.build(other) is not first and len(planned) == 2


@pytest.mark.parametrize("old, new, field, words", [
    ("points = [[0.0, 0.0, 0.0], [1.0, 0.0, 90.0]]", "points = [[0.0, 0.0, 0.0]]",
     "reference[0].points", ["at least 2"]),
    ("[1.0, 0.0, 90.0]]", "[1.0, 0.0]]", "reference[0].points[1]", ["array of 3 numbers"]),
    ("90.0]]\n", "90.0]]\nspeed_fraction = 1.5\n", "reference[0].speed_fraction",
     ["(0, 1]"]),
    ("90.0]]\n", "90.0]]\nacceleration = 0.0\n", "reference[0].acceleration", ["> 0"]),
    ("90.0]]\n", "90.0]]\ntraction = 1\n", "reference[0].traction", ["true or false"]),
])
def test_bad_waypoints_name_the_field(tmp_path: Path, planned: list[tuple[Any, ...]], old: str,
                                      new: str, field: str, words: list[str]) -> None:
    assert old in WAYPOINTS + "\n"
    _refused(_study(tmp_path, (WAYPOINTS + "\n").replace(old, new)),
             [f"field '{field}'", *words])
    assert planned == []


CIRCLE = '[[reference]]\nname = "c"\ntype = "circle"\n'


def test_plant_options_are_checked_and_passed_on_in_radians(tmp_path: Path) -> None:
    plants = ('plants = [{ plant = "kinematic", actuation_delay = 0.05, start_delay = 1, '
              'estimate_error = [0.01, -0.02, 3.0] }]\n')
    study = load_study(_study(tmp_path, CIRCLE, top=plants))
    opts = study.plants[0].options
    assert opts["actuation_delay"] == 0.05 and opts["start_delay"] == 1
    np.testing.assert_allclose(opts["estimate_error"], (0.01, -0.02, math.radians(3.0)))
    for old, new, field, words in [
        ("actuation_delay = 0.05", "actuation_delay = 11.0", "plants[0].actuation_delay",
         ["outside 0..10 s"]),
        ("start_delay = 1", "start_delay = -1", "plants[0].start_delay", [">= 0"]),
        ("[0.01, -0.02, 3.0]", "[0.01, -0.02]", "plants[0].estimate_error",
         ["array of 3 numbers [m, deg]"]),
        ("[0.01, -0.02, 3.0]", '[0.01, -0.02, "3"]', "plants[0].estimate_error[2]",
         ["must be a number"]),
    ]:
        _refused(_study(tmp_path, CIRCLE, top=plants.replace(old, new)),
                 [f"field '{field}'", *words])


def test_the_documentation_page_is_rendered_from_the_schema() -> None:
    """The MkDocs hook replaces each marker of the file-format page by the schema's tables."""
    pytest.importorskip("mkdocs")
    import importlib.util

    spec = importlib.util.spec_from_file_location("hooks", ROOT / "docs" / "hooks.py")
    assert spec is not None and spec.loader is not None
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    page = (ROOT / "docs" / "reference" / "file-formats.md").read_text(encoding="utf-8")
    rendered = hooks.render_tables(page)
    assert "schema-table" not in rendered
    for kind in ("model", "study", "design"):
        assert reference_tables(kind).strip() in rendered
