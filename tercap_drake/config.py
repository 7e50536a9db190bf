"""Typed YAML configuration with one-line, path-qualified errors.

Stage: shared infrastructure. Files are loaded with Drake's own typed loader
(``pydrake.common.yaml.yaml_load_typed``: unknown keys and wrong types are errors). Before
handing the data to it we walk the YAML against the dataclass schema ourselves, so an error
names the file and the exact key (``scenario.yaml: patches[2].size: expected a list of 2
numbers, got 'big'``) instead of a bare conversion message.
"""

from __future__ import annotations

import dataclasses
import pathlib
import types
import typing

import yaml
from pydrake.common.yaml import yaml_load_typed


class ConfigError(ValueError):
    """A configuration or scenario file is wrong; the message is one line naming the place."""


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


def load_typed(schema, *, path: str | pathlib.Path | None = None, text: str | None = None,
               label: str | None = None):
    """Load ``schema`` (a dataclass type) from a YAML file or string, with clear errors."""
    label = label or (str(path) if path is not None else "<config>")
    if path is not None:
        p = pathlib.Path(path)
        if not p.is_file():
            raise ConfigError(f"{label}: no such file")
        text = p.read_text()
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
