"""Hypothesis profiles: CI replays a fixed set of examples, a developer's run explores.

``HYPOTHESIS_PROFILE=ci`` (set by ``.ci/run``) derandomises every property test, so
a CI result depends on the code alone. Without it each run draws new examples (and
keeps the failing ones in ``.hypothesis/``), which is how new edge cases are found;
pin each one with ``@example`` once fixed.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

from tests.factories import WriteStudy, write_study

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("dev", print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "dev"))


@pytest.fixture
def study_file(tmp_path: Path) -> WriteStudy:
    """``study_file(text, name="study.toml")``: the study file ``text`` written to ``tmp_path``
    (:func:`tests.factories.write_study`)."""

    def write(text: str, name: str = "study.toml") -> Path:
        return write_study(tmp_path, text, name)

    return write
