"""Seeded mutation fuzzing of model and study files.

Every mutated file either loads or is refused with a ModelError/StudyError that
names the file; no other exception. A hang is caught by the subprocess test's
timeout. The default run is small and fast; ``-m slow`` runs a larger corpus.
"""

from __future__ import annotations

import collections
import random
import re
import subprocess
import sys
from pathlib import Path

import pytest

from qpguide.errors import ModelError, QpguideError, StudyError
from qpguide.robot.loader import load_robot
from qpguide.studies.schema import load_study
from tests.factories import MODELS, ROOT, STUDIES

EXTREMES = ["0", "-1", "1e-324", "5e-324", "1e308", "-1e308", str(2**63 - 1), "-" + str(2**63),
            "1" + "0" * 30, "nan", "inf", "-inf", '"no"', '"1e3"', "true", "[]", "[1, 2]", "{}"]
NUMBER = re.compile(r"(?<![\w.\"-])-?\d+(\.\d+)?([eE][-+]?\d+)?(?![\w.\"])")


def _mutate(text: str, rng: random.Random) -> bytes:
    """One random mutation of ``text`` (a TOML file), as bytes."""
    lines = text.split("\n")
    kind = rng.choice(["delete", "duplicate", "number", "number", "number", "boolean",
                       "bytes", "nesting", "truncate", "swap"])
    if kind == "delete" and lines:
        del lines[rng.randrange(len(lines))]
    elif kind == "duplicate":
        keyed = [i for i, ln in enumerate(lines) if re.match(r"\s*[\w.\"]+\s*=", ln)]
        if keyed:
            i = rng.choice(keyed)
            lines.insert(i, lines[i])
    elif kind == "number":
        spots = [(i, m) for i, ln in enumerate(lines) if not ln.lstrip().startswith("#")
                 for m in NUMBER.finditer(ln.split("#")[0])]
        if spots:
            i, m = rng.choice(spots)
            ln = lines[i]
            lines[i] = ln[:m.start()] + rng.choice(EXTREMES) + ln[m.end():]
    elif kind == "boolean":
        bools = [i for i, ln in enumerate(lines) if re.search(r"=\s*(true|false)\b", ln)]
        if bools:
            i = rng.choice(bools)
            lines[i] = re.sub(r"\b(true|false)\b", rng.choice(['"no"', '"yes"', "0", "1"]),
                              lines[i], count=1)
        else:  # add a boolean where a number is expected
            lines.append(rng.choice(["compiled = \"no\"", "name = true"]))
    elif kind == "bytes":
        data = "\n".join(lines).encode("utf-8")
        at = rng.randrange(len(data) + 1)
        return data[:at] + rng.choice([b"\xff", b"\xc3", b"\xfe\xff", b"\x80\x80"]) + data[at:]
    elif kind == "nesting":
        depth = rng.choice([20, 100, 1500, 10000])
        keyed = [i for i, ln in enumerate(lines) if re.match(r"\s*\w+\s*=", ln)]
        if keyed:
            i = rng.choice(keyed)
            key = lines[i].split("=")[0]
            lines[i] = f"{key}= {'[' * depth}1{']' * depth}"
    elif kind == "truncate":
        data = "\n".join(lines).encode("utf-8")
        return data[:rng.randrange(len(data) + 1)]
    elif kind == "swap" and len(lines) > 2:
        i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
        lines[i], lines[j] = lines[j], lines[i]
    return "\n".join(lines).encode("utf-8")


def _sources(folder: Path, absolute_models: bool) -> list[str]:
    texts = []
    for p in sorted(folder.glob("*.toml")):
        text = p.read_text(encoding="utf-8")
        if absolute_models:
            text = text.replace('"../models/', f'"{MODELS}/').replace("count = 100", "count = 3")
        texts.append(text)
    return texts


def _corpus(folder: Path, n: int, seed: int, absolute_models: bool = False) -> list[bytes]:
    rng = random.Random(seed)
    texts = _sources(folder, absolute_models)
    out = []
    for _ in range(n):
        data = rng.choice(texts)
        for _ in range(rng.choice([1, 1, 1, 2, 3])):
            data = _mutate(data.decode("utf-8", errors="surrogateescape")
                           if isinstance(data, bytes) else data, rng) \
                if not isinstance(data, bytes) or _is_utf8(data) else data
        out.append(data if isinstance(data, bytes) else data.encode("utf-8"))
    return out


def _is_utf8(data: bytes) -> bool:
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return True


def _run(corpus: list[bytes], tmp_path: Path, load, error: type[Exception],
         prefix: str) -> collections.Counter[str]:
    outcomes: collections.Counter[str] = collections.Counter()
    for k, data in enumerate(corpus):
        path = tmp_path / f"{prefix}{k:04d}.toml"
        path.write_bytes(data)
        try:
            load(path)
            outcomes["loaded"] += 1
        except QpguideError as exc:
            assert isinstance(exc, error), f"{path}: {type(exc).__name__}: {exc}"
            assert str(path) in str(exc), f"{path}: message does not name the file: {exc}"
            outcomes[type(exc).__name__] += 1
        except Exception as exc:  # the failure this test exists for
            raise AssertionError(f"{path}: {type(exc).__name__}: {exc}\n{data[:2000]!r}") \
                from exc
    return outcomes


def _load_model(path: Path) -> None:
    load_robot(path, analysis_only=True)


def _fuzz(tmp_path: Path, n_models: int, n_studies: int, seed: int) -> None:
    models = _run(_corpus(MODELS, n_models, seed), tmp_path, _load_model, ModelError, "m")
    studies = _run(_corpus(STUDIES, n_studies, seed + 1, absolute_models=True), tmp_path,
                   load_study, StudyError, "s")
    print(f"\nfuzz: {n_models} model mutations {dict(models)}; "
          f"{n_studies} study mutations {dict(studies)}")
    # The corpus reaches both outcomes: a loader that refused everything, or accepted
    # everything, would pass the per-case checks above.
    assert models["loaded"] > 0 and models["ModelError"] > 0
    assert studies["loaded"] > 0 and studies["StudyError"] > 0


def test_fuzz_model_and_study_files(tmp_path: Path) -> None:
    _fuzz(tmp_path, 300, 100, seed=15)


@pytest.mark.slow
def test_fuzz_model_and_study_files_large(tmp_path: Path) -> None:
    _fuzz(tmp_path, 3000, 1000, seed=1515)


def test_fuzz_through_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A subset through ``main(["check-model", ...])``: exit 0, 1 or 2, never a traceback."""
    from qpguide.cli import main

    codes: collections.Counter[int] = collections.Counter()
    for k, data in enumerate(_corpus(MODELS, 20, seed=7)):
        path = tmp_path / f"c{k:03d}.toml"
        path.write_bytes(data)
        rc = main(["check-model", str(path)])
        err = capsys.readouterr().err
        assert rc in (0, 1, 2) and "Traceback" not in err and "internal error" not in err, err
        if rc == 2:
            assert str(path) in err
        codes[rc] += 1
    print(f"\ncli fuzz: exit codes {dict(codes)}")


def test_fuzz_cli_in_a_subprocess(tmp_path: Path) -> None:
    """A handful in a real process with a timeout: a hang would fail here, not stall CI."""
    for k, data in enumerate(_corpus(MODELS, 4, seed=99)):
        path = tmp_path / f"p{k}.toml"
        path.write_bytes(data)
        proc = subprocess.run([sys.executable, "-m", "qpguide", "check-model", str(path)],
                              capture_output=True, text=True, timeout=30, cwd=ROOT)
        assert proc.returncode in (0, 1, 2), proc.stderr
        assert "Traceback" not in proc.stderr
