"""MkDocs hook: the file-format reference is rendered from the code's own schema.

``docs/reference/file-formats.md`` holds one marker per file kind,
``<!-- schema-table: KIND -->`` with KIND in ``model``, ``study`` and ``design``.
At build time each marker is replaced by ``function(KIND)``, the Markdown the
schema code renders for that file kind, so the page cannot drift from what the
loaders accept. :data:`RENDER` names that function; when it cannot be imported
the build fails and says so (the page never ships without its tables).
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Callable
from typing import Any

from mkdocs.exceptions import PluginError

RENDER = "qpguide.cli.schema:reference_tables"
"""``module:function``; ``function(kind) -> str`` renders a Markdown table per file kind."""

PAGE = "reference/file-formats.md"
"""The page, relative to ``docs/``, whose markers are replaced."""

KINDS = ("model", "study", "design")
"""The file kinds the page documents; each needs exactly one marker."""

MARKER = re.compile(r"<!--\s*schema-table:\s*([a-z_]+)\s*-->")


def _renderer() -> Callable[[str], str]:
    """The function :data:`RENDER` names, or a build error that says what is missing."""
    module_name, _, attr = RENDER.partition(":")
    what = f"docs/hooks.py: RENDER = {RENDER!r}"
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise PluginError(
            f"{what}: cannot import {module_name!r} ({exc}). {PAGE} is rendered from the "
            "code's own schema: install qpguide in this environment (pip install -e "
            "'.[docs]') or point RENDER at the module that renders the schema tables."
        ) from exc
    function = getattr(module, attr, None)
    if not callable(function):
        raise PluginError(
            f"{what}: {module_name} has no function {attr!r}. {PAGE} needs "
            f"{attr}(kind) -> str, the Markdown table of one file kind (kind in "
            f"{', '.join(KINDS)}), from the schema code; until it exists the file-format "
            "reference cannot be built. Set RENDER to the function's 'module:name'."
        )
    return function


def render_tables(markdown: str) -> str:
    """``markdown`` with every schema marker replaced by the rendered table of its kind."""
    found = MARKER.findall(markdown)
    unknown = sorted(set(found) - set(KINDS))
    if unknown:
        raise PluginError(f"docs/{PAGE}: unknown file kind(s) in a schema-table marker: "
                          f"{', '.join(unknown)} (use {', '.join(KINDS)})")
    counts = {kind: found.count(kind) for kind in KINDS}
    wrong = [f"{kind} ({n})" for kind, n in counts.items() if n != 1]
    if wrong:
        raise PluginError(f"docs/{PAGE}: each file kind needs exactly one marker "
                          f"'<!-- schema-table: KIND -->'; found {', '.join(wrong)}")
    render = _renderer()

    def table(match: re.Match[str]) -> str:
        kind = match.group(1)
        text = render(kind)
        if not isinstance(text, str) or not text.strip():
            raise PluginError(f"docs/hooks.py: {RENDER}({kind!r}) returned "
                              f"{type(text).__name__} {text!r:.60}, not Markdown text")
        return text.strip()

    return MARKER.sub(table, markdown)


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """MkDocs event: render the schema tables into the file-format reference."""
    if page.file.src_uri != PAGE:
        return markdown
    return render_tables(markdown)
