"""File schemas: pydantic models that read model and study files and say what they hold.

A file kind is a tree of :class:`Table` models whose fields carry a :class:`Check` as
metadata. The same declaration validates a file (:func:`validate_file`: ``<file>: field
'<path>': <problem> (<fix>)``, an unknown key with the nearest allowed one), gives its
JSON Schema (:func:`json_schema`) and its reference tables (:func:`reference_markdown`).
"""

from __future__ import annotations

import difflib
import json
import math
import re
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, ValidationError, model_validator
from pydantic.json_schema import GenerateJsonSchema
from pydantic_core import CoreSchema, core_schema

from qpguide import validate

__all__ = ["read_toml", "read_toml_text", "check_tree", "MAX_DEPTH", "MAX_INT", "Table",
           "Check", "Num", "Int", "Bool", "Str", "StrList", "Vec", "Tagged", "PerWheel",
           "FreeTable", "Floats", "OneOrMany", "one_or_many", "FieldValueError", "problem",
           "validate_file", "field_error", "check_value", "json_schema", "reference_markdown"]


MAX_FILE_BYTES = 4 * 1024 * 1024
"""Largest model or study file read [bytes]: the shipped ones are a few kB."""

MAX_DEPTH = 16
"""Deepest nesting of tables and arrays accepted in a file (the schemas need 4)."""

MAX_INT = 2**63 - 1
"""Largest integer magnitude accepted: TOML's own limit (64-bit signed)."""


def read_toml(path: str | Path, error: type[Exception]) -> dict[str, Any]:
    """The parsed table of a TOML file (:func:`read_toml_text`)."""
    return read_toml_text(path, error)[0]


def read_toml_text(path: str | Path, error: type[Exception]) -> tuple[dict[str, Any], str]:
    """The parsed table and the text of a model or study file; any problem is an ``error``
    (``ModelError``, ``StudyError``) naming the file."""
    p = Path(path)
    try:
        raw = p.read_bytes() if p.stat().st_size <= MAX_FILE_BYTES else None
    except FileNotFoundError:
        raise error(
            f"{p}: file not found (check the path; relative paths start at {Path.cwd()})"
        ) from None
    except IsADirectoryError:
        raise error(f"{p}: is a folder, not a file (give the path of a .toml file)") from None
    except OSError as exc:
        raise error(f"{p}: cannot be read: {exc.strerror or exc}") from None
    if raw is None:
        raise error(f"{p}: larger than {MAX_FILE_BYTES // (1024 * 1024)} MiB, not a model or "
                    "study file (check the path)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise error(f"{p}: not UTF-8 text: byte 0x{raw[exc.start]:02x} at line {line} "
                    "(save the file as UTF-8)") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{p}: not valid TOML: {exc} (fix the syntax at that line)") from None
    except RecursionError:
        raise error(f"{p}: not valid TOML: arrays or tables nested too deeply (at most "
                    f"{MAX_DEPTH} levels)") from None
    check_tree(data, str(p), error)
    return data, text


def check_tree(data: Any, source: str, error: type[Exception]) -> None:
    """Raise ``error`` for nesting deeper than :data:`MAX_DEPTH` or integers beyond
    :data:`MAX_INT` (files, and values from elsewhere such as overrides)."""
    stack: list[tuple[Any, str, int]] = [(data, "", 0)]
    while stack:
        value, where, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise error(f"{source}: field '{where}': nested more than {MAX_DEPTH} levels deep "
                        "(a model or study file needs a few; remove the extra brackets)")
        if isinstance(value, Mapping):
            for k, v in value.items():
                stack.append((v, f"{where}.{k}" if where else str(k), depth + 1))
        elif isinstance(value, list):
            for i, v in enumerate(value):
                stack.append((v, f"{where}[{i}]", depth + 1))
        elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > MAX_INT:
            raise error(f"{source}: field '{where}': integer {validate.show(value)} is beyond "
                        "the 64-bit range of TOML (give a plausible value; see the field's "
                        "range in the file format's documentation)")


class FieldValueError(ValueError):
    """A value's problem, raised by a check; ``loc`` continues the field's path."""

    def __init__(self, text: str, loc: tuple[str | int, ...] = ()) -> None:
        super().__init__(text)
        self.text = text
        self.loc = loc


def problem(text: str, fix: str = "", loc: tuple[str | int, ...] = ()) -> FieldValueError:
    """``FieldValueError("<text> (<fix>)")``."""
    return FieldValueError(text + (f" ({fix})" if fix else ""), loc)


def at(check: Check, v: Any, *loc: str | int) -> Any:
    """``check.check(v)``, a problem located at ``loc`` within the field."""
    try:
        return check.check(v)
    except FieldValueError as exc:
        raise FieldValueError(exc.text, (*loc, *exc.loc)) from None


_NAME = "\x00"


class _RawError(ValueError):
    pass


def _validated(check: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """A :mod:`qpguide.validate` check raising :class:`FieldValueError`."""
    try:
        return check(_NAME, *args, error=_RawError, **kwargs)
    except _RawError as exc:
        raise FieldValueError(str(exc).removeprefix(_NAME + ": ")) from None


def short(v: Any, limit: int = 80) -> str:
    """``repr(v)`` cut to ``limit`` characters (a mutated file may hold a huge value)."""
    r = validate.show(v)
    return r if len(r) <= limit else r[:limit] + "..."


class Check:
    """Metadata of a field: its check (:meth:`check`) and its JSON Schema (:meth:`json`)."""

    def __get_pydantic_core_schema__(self, source: Any, handler: Any) -> CoreSchema:
        return core_schema.no_info_plain_validator_function(
            self.check, json_schema_input_schema=self.input_schema(handler))

    def __get_pydantic_json_schema__(self, cs: CoreSchema, handler: Any) -> dict[str, Any]:
        return self.json()

    def input_schema(self, handler: Any) -> CoreSchema | None:
        return None

    def check(self, v: Any) -> Any:
        raise NotImplementedError

    def json(self) -> dict[str, Any]:
        raise NotImplementedError


@dataclass(frozen=True)
class Num(Check):
    """A finite real number (TOML integer or float, not a boolean) within ``[lo, hi]``.

    ``lo_open``/``hi_open`` exclude a bound; ``zero_ok`` accepts 0 besides; ``inf_ok``
    accepts ``"inf"``; ``interval``: "must be a finite number in [lo, hi]" rather than
    "is outside lo..hi".
    """

    lo: float = -math.inf
    hi: float = math.inf
    unit: str = ""
    fix: str = ""
    lo_open: bool = False
    hi_open: bool = False
    zero_ok: bool = False
    inf_ok: bool = False
    interval: bool = False

    def check(self, v: Any) -> float:
        if self.inf_ok and v == "inf":
            return math.inf
        if (self.lo_open or self.hi_open or self.interval
                or not (math.isfinite(self.lo) and math.isfinite(self.hi))):
            return float(_validated(validate.number, v, unit=self.unit, lo=self.lo, hi=self.hi,
                                    lo_open=self.lo_open, hi_open=self.hi_open, fix=self.fix))
        return float(_validated(validate.within, v, self.lo, self.hi, unit=self.unit,
                                fix=self.fix, zero_ok=self.zero_ok))

    def json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"type": "number"}
        if math.isfinite(self.lo):
            out["exclusiveMinimum" if self.lo_open else "minimum"] = self.lo
        if math.isfinite(self.hi):
            out["exclusiveMaximum" if self.hi_open else "maximum"] = self.hi
        if self.zero_ok:
            out = {"anyOf": [{"const": 0}, out]}
        if self.inf_ok:
            out = {"anyOf": [out, {"const": "inf"}]}
        return {**out, "unit": self.unit} if self.unit and self.unit != "-" else out


@dataclass(frozen=True)
class Int(Check):
    """A TOML integer in ``[lo, hi]`` (``whole``: an integral float too)."""

    lo: int | None = None
    hi: int | None = None
    fix: str = ""
    whole: bool = False

    def check(self, v: Any) -> int:
        if self.whole:
            return int(_validated(validate.integer, v, minimum=self.lo, maximum=self.hi,
                                  fix=self.fix))
        if isinstance(v, bool) or not isinstance(v, int):
            raise problem(f"must be an integer, got {short(v)}", self.fix)
        if self.lo is not None and v < self.lo:
            raise problem(f"must be >= {self.lo}, got {validate.show(v)}", self.fix)
        if self.hi is not None and v > self.hi:
            raise problem(f"{validate.show(v)} is outside {self.lo}..{self.hi}",
                          f"fix: {self.fix}" if self.fix else "")
        return v

    def json(self) -> dict[str, Any]:
        bounds = {"minimum": self.lo, "maximum": self.hi}
        return {"type": "integer", **{k: v for k, v in bounds.items() if v is not None}}


@dataclass(frozen=True)
class Bool(Check):
    """A TOML boolean: ``"no"``, 0 and 1 are refused."""

    def check(self, v: Any) -> bool:
        return bool(_validated(validate.boolean, v))

    def json(self) -> dict[str, Any]:
        return {"type": "boolean"}


@dataclass(frozen=True)
class Str(Check):
    """A string, one of ``choices`` if given (``what`` names it in the message)."""

    choices: tuple[str, ...] = ()
    what: str = "value"
    pattern: str = ""
    pattern_fix: str = ""

    def check(self, v: Any) -> str:
        if not isinstance(v, str):
            raise problem(f"must be a string, got {short(v)}")
        if self.choices and v not in self.choices:
            raise problem(f"unknown {self.what} {short(v)}",
                          f"use one of {', '.join(self.choices)}")
        if self.pattern and not re.fullmatch(self.pattern, v):
            raise problem(f"{v!r} is not a valid name", self.pattern_fix)
        return v

    def json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"type": "string"}
        if len(self.choices) == 1:
            out["const"] = self.choices[0]
        elif self.choices:
            out["enum"] = list(self.choices)
        if self.pattern:
            out["pattern"] = f"^{self.pattern}$"
        return out


@dataclass(frozen=True)
class StrList(Check):
    """A string or an array of strings (a tuple), each one of ``choices`` if given."""

    choices: tuple[str, ...] = ()
    what: str = "value"
    fix: str = ""
    nonempty: bool = False

    def check(self, v: Any) -> tuple[str, ...]:
        items = [v] if isinstance(v, str) else v
        if not isinstance(items, list) or not all(isinstance(s, str) for s in items):
            raise problem(f"must be a string or an array of strings, got {short(v)}")
        if self.nonempty and not items:
            raise problem("is empty", self.fix)
        for s in items:
            if self.choices and s not in self.choices:
                raise problem(f"unknown {self.what} {s!r}",
                              self.fix or f"use one of {', '.join(self.choices)}")
        return tuple(items)

    def json(self) -> dict[str, Any]:
        one: dict[str, Any] = {"type": "string"}
        if self.choices:
            one["enum"] = list(self.choices)
        many: dict[str, Any] = {"type": "array", "items": one}
        if self.nonempty:
            many["minItems"] = 1
        return {"anyOf": [one, many]}


@dataclass(frozen=True)
class Vec(Check):
    """A fixed-length array of numbers, component ``i`` checked by ``parts[i]``."""

    parts: tuple[Num, ...]

    @classmethod
    def of(cls, n: int, num: Num) -> Vec:
        return cls((num,) * n)

    def check(self, v: Any) -> tuple[float, ...]:
        n = len(self.parts)
        units = ", ".join(dict.fromkeys(p.unit for p in self.parts if p.unit))
        if not isinstance(v, list | tuple) or len(v) != n:
            raise problem(f"must be an array of {n} numbers{f' [{units}]' if units else ''}, "
                          f"got {short(v)}")
        return tuple(at(p, x, i) for i, (p, x) in enumerate(zip(self.parts, v, strict=True)))

    def json(self) -> dict[str, Any]:
        out = {"type": "array", "prefixItems": [p.json() for p in self.parts],
               "minItems": len(self.parts), "maxItems": len(self.parts)}
        units = [p.unit for p in self.parts]
        if any(u and u != "-" for u in units):
            out["unit"] = units[0] if len(set(units)) == 1 else ", ".join(u or "-" for u in units)
        return out


@dataclass(frozen=True)
class Floats(Check):
    """An array of at least ``min_items`` values, each checked by ``item`` (``per_wheel``:
    or a single value for every wheel)."""

    item: Check
    min_items: int = 1
    per_wheel: bool = False

    def check(self, v: Any) -> Any:
        if self.per_wheel and not isinstance(v, list):
            return self.item.check(v)
        if not self.per_wheel and (not isinstance(v, list | tuple) or len(v) < self.min_items):
            raise problem(f"must be an array of at least {self.min_items} numbers, got "
                          f"{short(v)}")
        return tuple(at(self.item, x, i) for i, x in enumerate(v))

    def json(self) -> dict[str, Any]:
        one = self.item.json()
        out: dict[str, Any] = {"type": "array", "items": one, "minItems": self.min_items}
        if self.per_wheel:
            out = {"anyOf": [one, out]}
        return {**out, "unit": one["unit"]} if "unit" in one else out


def PerWheel(item: Num | Int) -> Floats:
    """One value for every wheel, or an array of one per wheel (the length is checked later)."""
    return Floats(item, per_wheel=True)


@dataclass(frozen=True)
class Tagged(Check):
    """A table whose ``key`` (e.g. ``type``) picks its model; ``other`` checks a value that
    is not a table (a model file's name instead of a robot table)."""

    key: str
    members: Mapping[str, type[BaseModel]]
    other: Check | None = None

    def input_schema(self, handler: Any) -> CoreSchema:
        schemas = [handler.generate_schema(m) for m in self.members.values()]
        if self.other is not None:
            schemas.insert(0, core_schema.any_schema())
        return core_schema.union_schema(schemas)

    def check(self, v: Any) -> Any:
        if not isinstance(v, Mapping) and self.other is not None:
            return self.other.check(v)
        if not isinstance(v, Mapping):
            raise problem(f"must be a table, got {short(v)}")
        if len(self.members) == 1:
            return next(iter(self.members.values())).model_validate(v)
        tag = v.get(self.key)
        if self.key not in v:
            raise problem("is missing", f"add it: one of {', '.join(self.members)}", (self.key,))
        if not isinstance(tag, str) or tag not in self.members:
            raise problem(f"unknown value {short(tag)}", f"use one of {', '.join(self.members)}",
                          (self.key,))
        return self.members[tag].model_validate(v)

    def __get_pydantic_json_schema__(self, cs: CoreSchema, handler: Any) -> dict[str, Any]:
        js = dict(handler(cs))
        if self.other is not None:
            js["anyOf"] = [self.other.json(), *js["anyOf"][1:]]
        return js


@dataclass(frozen=True)
class FreeTable(Check):
    """A table of keys checked elsewhere (options passed on), its ``bools`` TOML booleans."""

    what: str = "a table"
    fix: str = ""
    bools: tuple[str, ...] = ()

    def check(self, v: Any) -> dict[str, Any]:
        if not isinstance(v, Mapping):
            raise problem(f"must be {self.what}, got {short(v)}", self.fix)
        for k in self.bools:
            if k in v:
                at(Bool(), v[k], k)
        return dict(v)

    def json(self) -> dict[str, Any]:
        return {"type": "object", "properties": {k: {"type": "boolean"} for k in self.bools}}


def one_or_many(v: Any) -> Any:
    """``[v]`` for a single string or table (``robots = "x.toml"``, one ``[wheel]``)."""
    return [v] if isinstance(v, str | Mapping) else v


class OneOrMany:
    """Metadata of an array that may also be written as a single item (:func:`one_or_many`)."""

    def __get_pydantic_core_schema__(self, source: Any, handler: Any) -> CoreSchema:
        return core_schema.no_info_before_validator_function(one_or_many, handler(source))

    def __get_pydantic_json_schema__(self, cs: CoreSchema, handler: Any) -> dict[str, Any]:
        js = dict(handler(cs))
        return {"anyOf": [js["items"], js]} if "items" in js else js


class Table(BaseModel):
    """A TOML table: unknown keys refused (with a misspelling hint), missing keys named."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True,
                              arbitrary_types_allowed=True)

    @classmethod
    def keys(cls) -> list[str]:
        return [f.alias or name for name, f in cls.model_fields.items()]

    @model_validator(mode="before")
    @classmethod
    def _check_keys(cls, data: Any) -> Any:
        if not isinstance(data, Mapping):
            raise problem(f"must be a table, got {short(data)}")
        for name, f in cls.model_fields.items():
            key = f.alias or name
            if f.is_required() and key not in data:
                near = difflib.get_close_matches(key, [str(k) for k in data], n=1)
                hint = f"add it; the table has '{near[0]}', a misspelling?" if near else "add it"
                raise problem("is missing", hint, (key,))
        keys = cls.keys()
        unknown = sorted(str(k) for k in data if k not in keys)
        if unknown and cls.model_config.get("extra") == "forbid":
            near = difflib.get_close_matches(unknown[0], keys, n=1)
            hint = f"did you mean '{near[0]}'? " if near else ""
            raise problem("unknown key", f"{hint}keys allowed here: {', '.join(sorted(keys))}",
                          (unknown[0],))
        return data


def path_of(loc: Sequence[str | int]) -> str:
    """``("wheel", 0, "radius") -> "wheel[0].radius"``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif not str(part).startswith("function-"):
            out += f".{part}" if out else str(part)
    return out


def _message(exc: ValidationError) -> tuple[str, str]:
    """The path and the problem of the first error of ``exc``."""
    e = exc.errors(include_url=False)[0]
    loc = tuple(e["loc"])
    err = e.get("ctx", {}).get("error")
    if isinstance(err, FieldValueError):
        return path_of(loc + err.loc), err.text
    kind = e["type"]
    if kind == "list_type":
        return path_of(loc), f"must be an array, got {short(e['input'])}"
    if kind == "missing":
        return path_of(loc), "is missing (add it)"
    return path_of(loc), e["msg"]


def validate_file(model: type[Table] | Any, data: Any, source: str, error: type[Exception],
                  prefix: str = "") -> Any:
    """``model`` validated from ``data``, or ``error("<source>: field '<path>': ...")``."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        path, text = _message(exc)
        path = ".".join(p for p in (prefix, path) if p) or "<top level>"
        raise error(f"{source}: field '{path.replace('.[', '[')}': {text}") from None


def field_error(error: type[Exception], source: str, path: str, text: str,
                fix: str = "") -> Exception:
    """The error (not raised) for a check across fields, as :func:`validate_file` words it."""
    return error(f"{source}: field '{path}': {text}" + (f" ({fix})" if fix else ""))


def check_value(check: Check, value: Any, path: str, error: type[Exception]) -> Any:
    """``check`` applied to a value built in code: ``error("field '<path>': ...")``."""
    try:
        return check.check(value)
    except FieldValueError as exc:
        raise error(f"field '{path_of((path, *exc.loc))}': {exc.text}") from None


class _Schema(GenerateJsonSchema):
    """Pydantic's JSON Schema without titles and without ``null`` (TOML has none)."""

    def field_title_should_be_set(self, schema: Any) -> bool:
        return False

    def nullable_schema(self, schema: Any) -> dict[str, Any]:
        return self.generate_inner(schema["schema"])

    def default_schema(self, schema: Any) -> dict[str, Any]:
        out = super().default_schema(schema)
        return {k: v for k, v in out.items() if k != "default" or v is not None}


def json_schema(model: type[BaseModel], title: str) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a file kind whose top table is ``model``."""
    out = model.model_json_schema(schema_generator=_Schema)
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", **out, "title": title}


def _type_of(js: Mapping[str, Any]) -> str:
    if "$ref" in js:
        return "table"
    if "anyOf" in js:
        return " or ".join(dict.fromkeys(_type_of(s) for s in js["anyOf"]))
    if "const" in js and "type" not in js:
        return repr(js["const"]).replace("'", '"')
    t = js.get("type", "any")
    if t == "array":
        items = js.get("items") or (js.get("prefixItems") or [{}])[0]
        n = f"{js['minItems']} " if js.get("minItems") == js.get("maxItems") and \
            "prefixItems" in js else ""
        return f"array of {n}{_type_of(items)}"
    return {"number": "number", "integer": "integer", "string": "string",
            "boolean": "bool", "object": "table"}.get(t, str(t))


def reference_markdown(model: type[BaseModel], title: str, root: str = "") -> str:
    """The reference of a file kind as Markdown (headed ``## title`` unless it is empty):
    one table per TOML table, headed by its dotted key (``[[reference]] type = "circle"``)."""
    lines = [f"## {title}", ""] if title else []
    for key, sub in _tables(model, root):
        doc = (sub.__doc__ or "").strip().split("\n\n")[0]
        doc = re.sub(r":\w+:`", "`", " ".join(doc.split()).replace("``", "`"))
        head = f"[[{key[:-2]}]]" if key.endswith("[]") else f"[{key}]"
        if key.endswith(")"):
            base, tag = key.split(" (", 1)
            head = f"[[{base.removesuffix('[]')}]] {tag[:-1]}"
        lines += [f"### `{head}`" if key else "### top level", "", doc, "",
                  "| key | type | unit | range | default | description |",
                  "|---|---|---|---|---|---|"]
        props = sub.model_json_schema(schema_generator=_Schema)["properties"]
        for name, f in sub.model_fields.items():
            k = f.alias or name
            js = props.get(k, {})
            default = "required" if f.is_required() else _show_default(f.default,
                                                                        f.default_factory)
            desc = (f.description or "").replace("\n", " ").replace("|", "\\|")
            lines.append(f"| `{k}` | {_type_of(js)} | {js.get('unit', '')} | "
                         f"{_range_of(js)} | {default} | {desc} |")
        lines.append("")
    return "\n".join(lines)


def _range_of(js: Mapping[str, Any]) -> str:
    """The range or the allowed values of a JSON Schema node."""
    if "anyOf" in js:
        return " or ".join(dict.fromkeys(r for a in js["anyOf"] if (r := _range_of(a))))
    if "const" in js:
        return f"`{json.dumps(js['const'])}`"
    if "enum" in js:
        return " \\| ".join(f"`{c}`" for c in js["enum"])
    if "prefixItems" in js:
        parts = [_range_of(p) for p in js["prefixItems"]]
        return parts[0] if len(set(parts)) == 1 else ", ".join(parts)
    if "items" in js:
        return _range_of(js["items"])
    lo, hi = (js.get(k, js.get(f"exclusive{k.title()}")) for k in ("minimum", "maximum"))
    lo_open, hi_open = "exclusiveMinimum" in js, "exclusiveMaximum" in js
    a, b = (str(x) if isinstance(x, int) else f"{x:g}" for x in (lo or 0, hi or 0))
    if lo is not None and hi is not None:
        if lo_open or hi_open:
            return f"{'(' if lo_open else '['}{a}, {b}{')' if hi_open else ']'}"
        return f"{a}..{b}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {a}"
    return "" if hi is None else f"{'<' if hi_open else '<='} {b}"


def _show_default(default: Any, factory: Any) -> str:
    v = factory() if factory is not None else default
    if isinstance(v, BaseModel):
        return "see below"
    if v is None or v == () or v == {} or v == []:
        return "none"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, str):
        return f'`"{v}"`'
    return f"`{list(v) if isinstance(v, tuple) else v}`".replace("'", '"')


def _tables(model: type[BaseModel], key: str) -> list[tuple[str, type[BaseModel]]]:
    """``model`` and every table model below it, with their dotted keys."""
    out = [(key, model)]
    for name, f in model.model_fields.items():
        k = f"{key}.{f.alias or name}".lstrip(".")
        for sub, suffix in _models_in(f.annotation, list(f.metadata)):
            out += _tables(sub, k + suffix)
    return out


def _models_in(t: Any, metadata: list[Any]) -> list[tuple[type[BaseModel], str]]:
    """The table models of an annotation, with the key suffix of each (``[]``, a tag)."""
    import typing

    for m in metadata:
        if isinstance(m, Tagged):
            if len(m.members) == 1:
                return [(next(iter(m.members.values())), "")]
            return [(sub, f" ({m.key} = \"{tag}\")") for tag, sub in m.members.items()]
    if isinstance(t, type) and issubclass(t, BaseModel):
        return [(t, "")]
    origin, args = typing.get_origin(t), typing.get_args(t)
    if origin is typing.Annotated:
        return _models_in(args[0], list(t.__metadata__))
    if origin is dict:
        return [(m, ".<name>" + s) for m, s in _models_in(args[1], [])]
    if origin in (list, tuple):
        return [(m, "[]" + s) for a in args if a is not Ellipsis for m, s in _models_in(a, [])]
    return [found for a in args for found in _models_in(a, [])]
