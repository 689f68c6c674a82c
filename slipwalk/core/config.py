"""Typed, frozen, validated configuration, loaded from TOML at the edge.

A configuration section is a frozen dataclass decorated with :func:`config_section`, whose
fields are declared with :func:`setting`: each carries its unit, a one-line description and
its allowed range. The decorator

* appends an attribute table (name, default, unit, description) to the class docstring, so
  ``help()`` and the README document every key from one source;
* validates every field on construction (type and range), raising :class:`FieldError`;
* calls the optional ``_check(self)`` hook for rules that involve several fields.

:func:`load_config` reads a TOML file (with ``include = [...]`` of other files, merged in
order, the including file last), applies ``--set section.key=value`` overrides, and builds the
root dataclass. Unknown keys, wrong types and out-of-range values are :class:`ConfigError`
that name the file (or ``--set``), the full key, the value and what is allowed, with the
closest valid key suggested for a typo.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
import typing
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, Literal, TypeVar, dataclass_transform, get_args, get_origin

from slipwalk.core.errors import ConfigError, FieldError, InputFileError

__all__ = [
    "config_section",
    "describe_keys",
    "dump_toml",
    "from_mapping",
    "load_config",
    "parse_override",
    "setting",
    "to_mapping",
    "toml_value",
]

T = TypeVar("T")
C = TypeVar("C")

_META = "slipwalk"


def setting(
    default: Any = dataclasses.MISSING,
    *,
    unit: str,
    doc: str,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    default_factory: Callable[[], Any] | None = None,
    length: int | None = None,
    min_length: int | None = None,
) -> Any:
    """Declare a configuration field.

    Args:
        default: Default value (immutable: numbers, strings, tuples).
        unit: Physical unit, ``"1"`` for dimensionless, ``"-"`` for labels and switches.
        doc: One-line description.
        ge, gt, le, lt: Bounds (inclusive or strict) on numbers, or on each item of a tuple.
        default_factory: For nested sections, the factory of the default instance.
        length: Exact length required of a tuple.
        min_length: Minimum length of a tuple.
    """
    meta = {
        _META: {
            "unit": unit,
            "doc": doc,
            "ge": ge,
            "gt": gt,
            "le": le,
            "lt": lt,
            "length": length,
            "min_length": min_length,
        }
    }
    if default_factory is not None:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _meta(f: dataclasses.Field[Any]) -> dict[str, Any]:
    return dict(f.metadata.get(_META, {}))


def _is_section(tp: Any) -> bool:
    return isinstance(tp, type) and getattr(tp, "__config_section__", False)


def _type_name(tp: Any) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return " or ".join(repr(a) for a in get_args(tp))
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0])}"
        plural = {float: "numbers", int: "integers", bool: "booleans", str: "strings"}
        return f"a list of {len(args)} " + (plural.get(args[0], "values") if args else "values")
    if _is_section(tp):
        return "a table"
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}.get(
        tp, getattr(tp, "__name__", str(tp))
    )


def _bounds_text(meta: Mapping[str, Any]) -> str:
    parts = []
    for key, sym in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")):
        if meta.get(key) is not None:
            parts.append(f"{sym} {meta[key]:g}")
    return " and ".join(parts)


def _allowed_text(tp: Any, meta: Mapping[str, Any]) -> str:
    text = _type_name(tp)
    if tp is float:
        text = "a finite number"
    bounds = _bounds_text(meta)
    if bounds:
        text += (" with each item " if get_origin(tp) is tuple else " ") + bounds
    if meta.get("length") is not None:
        text += f" (exactly {meta['length']} items)"
    if meta.get("min_length") is not None:
        text += f" (at least {meta['min_length']} items)"
    unit = meta.get("unit")
    if unit and unit not in ("-", "1"):
        text += f", in {unit}"
    return text


def _check_number(key: str, value: float, tp: Any, meta: Mapping[str, Any], shown: Any) -> None:
    allowed = _allowed_text(tp, meta)
    if isinstance(value, float) and not math.isfinite(value):
        raise FieldError(key, shown, allowed)
    for bound, ok in (
        ("ge", lambda v, b: v >= b),
        ("gt", lambda v, b: v > b),
        ("le", lambda v, b: v <= b),
        ("lt", lambda v, b: v < b),
    ):
        b = meta.get(bound)
        if b is not None and not ok(value, b):
            raise FieldError(key, shown, allowed)


def _validate_value(key: str, value: Any, tp: Any, meta: Mapping[str, Any]) -> Any:
    """Check (and normalize, int -> float, list -> tuple) one value against its type."""
    allowed = _allowed_text(tp, meta)
    origin = get_origin(tp)
    if origin is Literal:
        if value not in get_args(tp):
            raise FieldError(key, value, f"one of {', '.join(repr(a) for a in get_args(tp))}")
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise FieldError(key, value, allowed)
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            item_types = [args[0]] * len(value)
        else:
            if len(value) != len(args):
                raise FieldError(key, value, allowed)
            item_types = list(args)
        if meta.get("length") is not None and len(value) != meta["length"]:
            raise FieldError(key, value, allowed)
        if meta.get("min_length") is not None and len(value) < meta["min_length"]:
            raise FieldError(key, value, allowed)
        out = []
        for i, (item, item_tp) in enumerate(zip(value, item_types, strict=True)):
            if _is_section(item_tp):
                if not isinstance(item, item_tp):
                    raise FieldError(f"{key}[{i}]", item, "a table")
                out.append(item)
                continue
            item_meta = {k: meta.get(k) for k in ("ge", "gt", "le", "lt", "unit")}
            out.append(_validate_value(f"{key}[{i}]", item, item_tp, item_meta))
        return tuple(out)
    if _is_section(tp):
        if not isinstance(value, tp):
            raise FieldError(key, value, "a table")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise FieldError(key, value, allowed)
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise FieldError(key, value, allowed)
        _check_number(key, value, tp, meta, value)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise FieldError(key, value, allowed)
        _check_number(key, float(value), tp, meta, value)
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise FieldError(key, value, allowed)
        return value
    raise TypeError(f"unsupported configuration type {tp!r} for {key}")  # programming error


def _hints(cls: type) -> dict[str, Any]:
    cached = cls.__dict__.get("__config_hints__")
    if cached is None:
        cached = typing.get_type_hints(cls)
        cls.__config_hints__ = cached  # type: ignore[attr-defined]
    return cached


def _validate_section(obj: Any) -> None:
    hints = _hints(type(obj))
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        normalized = _validate_value(f.name, value, hints[f.name], _meta(f))
        if normalized is not value:
            object.__setattr__(obj, f.name, normalized)
    check = getattr(obj, "_check", None)
    if check is not None:
        check()


def _default_text(value: Any) -> str:
    if value is dataclasses.MISSING:
        return "(required)"
    if dataclasses.is_dataclass(value):
        return "(table)"
    if isinstance(value, tuple):
        return "[" + ", ".join(_default_text(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    return f"{value:g}" if isinstance(value, float) else str(value)


def _field_default(f: dataclasses.Field[Any]) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


# `setting` is deliberately not listed as a field specifier: a type checker then reads its call as
# a default value (every field has one), whatever the positional form of the call.
@dataclass_transform(frozen_default=True)
def config_section(cls: type[C]) -> type[C]:
    """Make ``cls`` a frozen, validated configuration dataclass and document its fields."""
    user_post_init = cls.__dict__.get("__post_init__")

    def __post_init__(self: Any) -> None:  # noqa: N807 - installed as the dataclass hook
        if user_post_init is not None:
            user_post_init(self)
        _validate_section(self)

    cls.__post_init__ = __post_init__  # type: ignore[attr-defined]
    dc = dataclasses.dataclass(frozen=True)(cls)
    dc.__config_section__ = True  # type: ignore[attr-defined]
    lines = ["", "", "Configuration keys (default, unit: description):", ""]
    for f in dataclasses.fields(dc):  # type: ignore[arg-type]
        meta = _meta(f)
        if not meta:
            raise TypeError(f"{cls.__name__}.{f.name} must be declared with setting()")
        lines.append(
            f"    {f.name} = {_default_text(_field_default(f))}  [{meta['unit']}]: {meta['doc']}"
        )
    dc.__doc__ = (dc.__doc__ or "").rstrip() + "\n".join(lines) + "\n"
    return dc


# --------------------------------------------------------------------------------------------
# Building sections from mappings (TOML tables), with the origin of every key for messages.
# --------------------------------------------------------------------------------------------

Sources = dict[str, str]  # dotted key -> file (or "--set") it was last set in


def _source_of(sources: Sources, key: str, fallback: str) -> str:
    """The file (or ``--set``) that set ``key``, a key inside it, or the nearest table holding it.

    A table that no source set as a whole (``foo`` of ``--set foo.bar=1``) is blamed on the
    first source that set a key inside it; then ``floor.patches[2].mu`` is looked up as
    ``floor.patches``, then ``floor``.
    """
    if key in sources:
        return sources[key]
    inside = key + "."
    for dotted, source in sources.items():
        if dotted.startswith(inside):
            return source
    probe = key
    while probe:
        if probe in sources:
            return sources[probe]
        last = probe.rpartition(".")[2]
        probe = probe[: probe.rindex("[")] if last.endswith("]") else probe.rpartition(".")[0]
    return fallback


def _suggest(name: str, candidates: list[str], prefix: str) -> str:
    close = difflib.get_close_matches(name, candidates, n=1, cutoff=0.6)
    return f"; did you mean {prefix + close[0]!r}?" if close else ""


def from_mapping(
    cls: type[T],
    data: Mapping[str, Any],
    *,
    prefix: str = "",
    sources: Sources | None = None,
    fallback_source: str = "<defaults>",
    base: T | None = None,
) -> T:
    """Build section ``cls`` from a (possibly partial) mapping.

    Keys absent from ``data`` take their value from ``base`` (by default, the field defaults),
    so that a nested section given in part keeps the defaults of its parent.
    """
    sources = sources or {}
    hints = _hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    for name in data:
        if name not in fields:
            key = prefix + name
            raise ConfigError(
                _source_of(sources, key, fallback_source),
                key,
                f"unknown key {key!r}{_suggest(name, list(fields), prefix)} "
                f"(valid keys here: {', '.join(fields)})",
                value=data[name],
            )
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        tp = hints[name]
        key = prefix + name
        current = getattr(base, name) if base is not None else _field_default(f)
        if name not in data:
            if current is dataclasses.MISSING:
                table = prefix.rstrip(".") or "the configuration"
                raise ConfigError(
                    _source_of(sources, prefix.rstrip("."), fallback_source),
                    key,
                    f"{table} has no {name!r}: {key} is required "
                    f"({_allowed_text(tp, _meta(f))}); required here: "
                    + ", ".join(
                        n for n, g in fields.items() if _field_default(g) is dataclasses.MISSING
                    ),
                )
            kwargs[name] = current
            continue
        value = data[name]
        src = _source_of(sources, key, fallback_source)
        if _is_section(tp):
            if not isinstance(value, Mapping):
                raise ConfigError(src, key, f"{key} = {value!r}: must be a table", value=value)
            kwargs[name] = from_mapping(
                tp,
                value,
                prefix=key + ".",
                sources=sources,
                fallback_source=fallback_source,
                base=current if current is not dataclasses.MISSING else None,
            )
            continue
        args = get_args(tp)
        if get_origin(tp) is tuple and args and _is_section(args[0]):
            if not isinstance(value, list | tuple) or not all(
                isinstance(v, Mapping) for v in value
            ):
                raise ConfigError(
                    src, key, f"{key} must be an array of tables ([[{key}]])", value=value
                )
            kwargs[name] = tuple(
                from_mapping(
                    args[0],
                    v,
                    prefix=f"{key}[{i}].",
                    sources=sources,
                    fallback_source=fallback_source,
                )
                for i, v in enumerate(value)
            )
            continue
        kwargs[name] = value
    try:
        return cls(**kwargs)
    except FieldError as exc:
        key = prefix + exc.key
        raise ConfigError(
            _source_of(sources, key, fallback_source),
            key,
            f"{key} = {_show_value(exc.value)}: must be {exc.allowed}",
            value=exc.value,
            allowed=exc.allowed,
        ) from None


def _show_value(value: Any) -> str:
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    return str(value)


def to_mapping(obj: Any) -> dict[str, Any]:
    """The plain-dict (TOML-ready) form of a section, every field included."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            out[f.name] = to_mapping(value)
        elif isinstance(value, tuple) and value and dataclasses.is_dataclass(value[0]):
            out[f.name] = [to_mapping(v) for v in value]
        elif isinstance(value, tuple):
            out[f.name] = list(value)
        else:
            out[f.name] = value
    return out


# --------------------------------------------------------------------------------------------
# TOML files, includes and overrides
# --------------------------------------------------------------------------------------------


def _read_toml(path: Path, included_from: Path | None = None) -> dict[str, Any]:
    """Parse one TOML file; every way it can be unreadable is a one-line error."""
    by = f" (included by {included_from})" if included_from is not None else ""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputFileError(str(path), f"configuration file not found{by}") from None
    except IsADirectoryError:
        raise InputFileError(str(path), f"is a directory, not a TOML file{by}") from None
    except PermissionError:
        raise InputFileError(str(path), f"cannot read the configuration file{by}") from None
    except (OSError, ValueError) as exc:  # a name too long, a NUL byte in it, ...
        reason = getattr(exc, "strerror", None) or str(exc)
        raise InputFileError(
            str(path), f"cannot read the configuration file: {reason}{by}"
        ) from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ConfigError(
            str(path),
            None,
            f"line {line}: byte 0x{raw[exc.start]:02x} is not UTF-8 text; a configuration file "
            "must be UTF-8 TOML",
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(path), None, f"not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(str(path), None, "not valid TOML: nested too deeply") from None


def _merge(
    dst: dict[str, Any], src: Mapping[str, Any], source: str, sources: Sources, at: str
) -> None:
    for key, value in src.items():
        dotted = at + key
        if isinstance(value, Mapping) and isinstance(dst.get(key), dict):
            _merge(dst[key], value, source, sources, dotted + ".")
        else:
            dst[key] = _deep_copy(value)
            sources[dotted] = source
            for sub in _walk_keys(value, dotted + "."):
                sources[sub] = source


def _walk_keys(value: Any, at: str) -> Iterator[str]:
    if isinstance(value, Mapping):
        for key, sub in value.items():
            yield at + key
            yield from _walk_keys(sub, at + key + ".")


def _deep_copy(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _deep_copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_deep_copy(v) for v in value]
    return value


def _load_with_includes(
    path: Path,
    merged: dict[str, Any],
    sources: Sources,
    stack: tuple[Path, ...],
    included_from: Path | None = None,
) -> None:
    try:
        resolved = path.resolve()
    except (OSError, ValueError, RuntimeError) as exc:
        by = f" (included by {included_from})" if included_from is not None else ""
        raise InputFileError(str(path), f"not a usable file name: {exc}{by}") from None
    if resolved in stack:
        chain = " -> ".join(str(p) for p in (*stack, resolved))
        raise ConfigError(str(path), "include", f"circular include: {chain}")
    data = _read_toml(path, included_from)
    includes = data.pop("include", [])
    if isinstance(includes, str):
        includes = [includes]
    if not isinstance(includes, list) or not all(isinstance(i, str) and i for i in includes):
        raise ConfigError(
            str(path),
            "include",
            "include must be a file path or a list of file paths (relative to this file)",
        )
    for inc in includes:
        _load_with_includes(path.parent / inc, merged, sources, (*stack, resolved), path)
    _merge(merged, data, str(path), sources, "")


def parse_override(text: str) -> tuple[list[str], Any]:
    """Parse ``section.key=value``; the value is read as TOML, else taken as a bare string."""
    if "=" not in text:
        raise ConfigError("--set", None, f"{text!r}: expected section.key=value")
    key, _, raw = text.partition("=")
    key = key.strip()
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ConfigError("--set", key, f"{text!r}: expected section.key=value")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError):
        value = raw
    if raw.lower() in ("nan", "+nan", "-nan"):
        value = float("nan")
    return parts, value


def load_config(
    root_cls: type[T],
    path: str | Path | None = None,
    overrides: list[str] | tuple[str, ...] = (),
) -> T:
    """Load ``path`` (if given), apply ``overrides``, and build ``root_cls``.

    Raises:
        ConfigError: unknown key, wrong type, out-of-range value, malformed override.
        InputFileError: the file (or an included one) is missing.
    """
    merged: dict[str, Any] = {}
    sources: Sources = {}
    fallback = "<defaults>"
    if path is not None:
        path = Path(path)
        fallback = str(path)
        _load_with_includes(path, merged, sources, ())
    for text in overrides:
        parts, value = parse_override(text)
        node = merged
        for i, part in enumerate(parts[:-1]):
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            elif not isinstance(child, dict):
                prefix = ".".join(parts[: i + 1])
                raise ConfigError("--set", prefix, f"{prefix} is a value, not a table")
            node = child
        node[parts[-1]] = value
        sources[".".join(parts)] = "--set"
    return from_mapping(root_cls, merged, sources=sources, fallback_source=fallback)


_TOML_ESCAPES = {
    "\\": "\\\\",
    '"': '\\"',
    "\b": "\\b",
    "\t": "\\t",
    "\n": "\\n",
    "\f": "\\f",
    "\r": "\\r",
}


def _toml_char(c: str) -> str:
    """One character of a TOML basic string, escaped where TOML requires it."""
    if c in _TOML_ESCAPES:
        return _TOML_ESCAPES[c]
    if ord(c) < 0x20 or ord(c) == 0x7F:
        return f"\\u{ord(c):04x}"
    return c


def toml_value(value: Any) -> str:
    """``value`` (bool, int, float, str, or a list of them) as a TOML literal."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        if math.isnan(value):
            return "nan"
        return repr(value)
    if isinstance(value, str):
        return '"' + "".join(_toml_char(c) for c in value) + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


def dump_toml(data: Mapping[str, Any], header: str = "") -> str:
    """Write a nested mapping (as from :func:`to_mapping`) as TOML text."""
    out: list[str] = [f"# {line}" if line else "#" for line in header.splitlines()]

    def emit(table: Mapping[str, Any], name: str) -> None:
        scalars = {
            k: v
            for k, v in table.items()
            if not isinstance(v, Mapping)
            and not (isinstance(v, list) and v and isinstance(v[0], Mapping))
        }
        if name and (scalars or not table):
            out.append(f"\n[{name}]")
        for k, v in scalars.items():
            out.append(f"{k} = {toml_value(v)}")
        for k, v in table.items():
            sub = f"{name}.{k}" if name else k
            if isinstance(v, Mapping):
                emit(v, sub)
            elif isinstance(v, list) and v and isinstance(v[0], Mapping):
                for item in v:
                    out.append(f"\n[[{sub}]]")
                    for ik, iv in item.items():
                        if isinstance(iv, Mapping):
                            raise TypeError("nested tables inside arrays of tables are unsupported")
                        out.append(f"{ik} = {toml_value(iv)}")

    emit(data, "")
    return "\n".join(out).lstrip("\n") + "\n"


def describe_keys(
    cls: type, prefix: str = "", instance: Any = None
) -> list[tuple[str, str, str, str]]:
    """Every key of a section tree as (dotted key, default, unit, description) rows.

    Defaults are read from ``instance`` (by default, the class defaults), so that a nested
    section whose parent overrides its defaults is shown with the values that apply.
    """
    rows: list[tuple[str, str, str, str]] = []
    hints = _hints(cls)
    for f in dataclasses.fields(cls):
        meta = _meta(f)
        tp = hints[f.name]
        key = prefix + f.name
        default = getattr(instance, f.name) if instance is not None else _field_default(f)
        if _is_section(tp):
            rows.extend(describe_keys(tp, key + ".", default))
            continue
        args = get_args(tp)
        if get_origin(tp) is tuple and args and _is_section(args[0]):
            rows.append((key, "[]", meta["unit"], meta["doc"]))
            rows.extend(describe_keys(args[0], key + "[].", None))
            continue
        rows.append((key, _default_text(default), meta["unit"], meta["doc"]))
    return rows
