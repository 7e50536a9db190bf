"""Typed YAML configuration with one-line, path-qualified errors.

Stage: shared infrastructure. Files are loaded with Drake's own typed loader
(``pydrake.common.yaml.yaml_load_typed``: unknown keys and wrong types are errors). Before
handing the data to it we walk the YAML against the dataclass schema ourselves, so an error
names the file and the exact key (``scenario.yaml: patches[2].size: expected a list of 2
numbers, got 'big'``) instead of a bare conversion message.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import types
import typing

import yaml
from pydrake.common.yaml import yaml_load_typed


class ConfigError(ValueError):
    """A configuration or scenario file is wrong; the message is one line naming the place."""


# Value rules a configuration field may carry (``field(..., rule=...)``); NaN fails every rule.
# Values must also be finite, unless the field says ``unlimited=True`` (there ``.inf`` means "no
# limit": e.g. max_rse: .inf switches that gate off), and at most the field's ``max`` where it has
# one (bounds that keep memory and time sane: a gait period of 1e308 s is no gait). A list value
# is checked element by element.
RULES = {
    "positive": lambda v: v > 0,
    "non-negative": lambda v: v >= 0,
    "in [0, 1]": lambda v: 0 <= v <= 1,
    "in (0, 1)": lambda v: 0 < v < 1,
    "at least 1": lambda v: v >= 1,
}


#: [Hz] the highest rate a loop may be given (a periodic event at 1e308 Hz never lets time advance)
MAX_RATE_HZ = 10000.0
#: the largest seed numpy and pycma take (32 bits)
MAX_SEED = 2 ** 32 - 1


def field(default=dataclasses.MISSING, *, factory=dataclasses.MISSING, rule: str | None = None,
          max: float | None = None, unlimited: bool = False):
    """A dataclass field with its default and its value rule (one of RULES) side by side, so the
    range a key accepts is read where the key is defined (``run_config.check_values``);
    ``max``: the largest value it takes; ``unlimited``: ``.inf`` is allowed (means no limit)."""
    if rule is not None and rule not in RULES:
        raise ValueError(f"unknown rule {rule!r} (one of {', '.join(RULES)})")
    meta = {k: v for k, v in (("rule", rule), ("max", max), ("unlimited", unlimited)) if v}
    return dataclasses.field(default=default, default_factory=factory, metadata=meta)


def rules_of(cls, prefix: str = "", what: str = "rule") -> dict[str, object]:
    """Dotted key -> rule (or ``what``: ``max``, ``unlimited``) for every field of a dataclass
    tree that has one."""
    out = {}
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        key = f"{prefix}{f.name}"
        if f.metadata.get(what):
            out[key] = f.metadata[what]
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            out.update(rules_of(tp, key + ".", what))
    return out


def nonfinite_keys(obj, where: str = "", unlimited=frozenset(), inf_ok: bool = False):
    """(dotted key, value) of every NaN float in a dataclass tree, and of every infinite one
    whose field is not ``unlimited``."""
    if dataclasses.is_dataclass(obj):
        for f in dataclasses.fields(obj):
            key = f"{where}.{f.name}" if where else f.name
            yield from nonfinite_keys(getattr(obj, f.name), key, unlimited, key in unlimited)
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            yield from nonfinite_keys(v, f"{where}[{i}]", unlimited, inf_ok)
    elif isinstance(obj, float) and (math.isnan(obj) or (math.isinf(obj) and not inf_ok)):
        yield where, obj


def _type_name(tp) -> str:
    return getattr(tp, "__name__", str(tp))


def _check(value, tp, where: str) -> None:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                _check(value, a, where)
                return
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(errors[0] if errors else f"{where}: unexpected value {value!r}")
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            where_ = f"{where}: " if where else ""  # the top level has no key
            raise ConfigError(f"{where_}expected a mapping of keys for {_type_name(tp)}, got {value!r}")
        hints = typing.get_type_hints(tp)
        known = [f.name for f in dataclasses.fields(tp)]
        for key, v in value.items():
            if key not in known:
                raise ConfigError(f"{where}.{key}: unknown key (allowed: {', '.join(known)})".lstrip("."))
            _check(v, hints[key], f"{where}.{key}".lstrip("."))
        return
    if origin is list:
        if not isinstance(value, list):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        for i, v in enumerate(value):
            _check(v, args[0], f"{where}[{i}]")
        return
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {value!r}")
        for k, v in value.items():
            if not isinstance(k, str):
                raise ConfigError(f"{where}: keys must be names, got {k!r}")
            _check(v, args[1], f"{where}.{k}")
        return
    if tp is float:
        if isinstance(value, str):  # PyYAML reads 1.0e8 (no exponent sign) as a string
            try:
                float(value)
                return
            except ValueError:
                pass
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a name (string), got {value!r}")
        return


def read_text_file(path, label: str | None = None) -> str:
    """A text file's contents: ConfigError (one line) if it is missing, unreadable, binary (holds
    NUL bytes) or not UTF-8."""
    p = pathlib.Path(path)
    label = label or str(p)
    if not p.is_file():
        raise ConfigError(f"{label}: no such file")
    try:
        data = p.read_bytes()
    except OSError as e:
        raise ConfigError(f"{label}: cannot read it ({e.strerror})") from None
    if b"\0" in data:
        raise ConfigError(f"{label}: a binary file, not text (NUL byte at {data.index(bytes(1))})")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{label}: not UTF-8 text (byte {e.start})") from None


def load_typed(schema, *, path: str | pathlib.Path | None = None, text: str | None = None,
               label: str | None = None):
    """Load ``schema`` (a dataclass type) from a YAML file or string, with clear errors."""
    label = label or (str(path) if path is not None else "<config>")
    if path is not None:
        text = read_text_file(path, label)
    text = text or ""
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ConfigError(f"{label}: not valid YAML ({str(e).splitlines()[0]})") from None
    if raw is None:
        raw = {}
    try:
        _check(raw, schema, "")
    except ConfigError as e:
        raise ConfigError(f"{label}: {e}") from None
    try:
        return yaml_load_typed(schema=schema, data=text) if raw else schema()
    except Exception as e:  # Drake's loader found something our walk did not
        raise ConfigError(f"{label}: {str(e).splitlines()[0]}") from None


def parse_assignment(text: str, label: str = "--set") -> tuple[str, object]:
    """``key=value`` (``--set mapping.noise=0.1``): the dotted key and the value read as YAML
    (numbers, true/false, null, [lists], names)."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"{label} {text!r}: expected KEY=VALUE, e.g. mapping.noise=0.1")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as e:
        raise ConfigError(f"{label} {key}: not a YAML value ({str(e).splitlines()[0]})") from None
    return key, value


def set_key(cfg, key: str, value, label: str = "--set") -> None:
    """Set the dotted ``key`` of a dataclass tree to ``value``, checked against the field's type
    as a file's value would be (ConfigError naming the key). Floats given as integers become
    floats; a mapping sets the keys of a section."""
    parts = key.split(".")
    obj = cfg
    for i, part in enumerate(parts):
        if not dataclasses.is_dataclass(obj):
            raise ConfigError(f"{label} {key}: {'.'.join(parts[:i])} has no keys")
        names = [f.name for f in dataclasses.fields(obj)]
        if part not in names:
            where = ".".join(parts[:i + 1])
            raise ConfigError(f"{label} {where}: unknown key (allowed: {', '.join(names)})")
        if i < len(parts) - 1:
            obj = getattr(obj, part)
    tp = typing.get_type_hints(type(obj))[parts[-1]]
    try:
        _check(value, tp, key)
    except ConfigError as e:
        raise ConfigError(f"{label} {e}") from None
    if dataclasses.is_dataclass(tp):
        section = getattr(obj, parts[-1])
        for k, v in value.items():
            set_key(section, k, v, label=f"{label} {key}.")
        return
    if tp is float and not isinstance(value, bool):
        value = float(value)
    elif typing.get_origin(tp) is list and typing.get_args(tp) and typing.get_args(tp)[0] is float:
        value = [float(v) for v in value]
    setattr(obj, parts[-1], value)
