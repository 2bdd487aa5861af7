"""One way to read a config: the TOML loader (gaitpref.files.load_toml), one coercer keyed on
each field's declared type, and one builder that makes a frozen dataclass from a table. The
training config, the language config (file, environment and flags), the study tasks and the
user study all read through here; each then checks its own rules (ranges, choices) in its
`validate`, raising ConfigError that names the key.

The coercer, for a field declared as
- bool: true/false, or the words on/off, yes/no, 1/0 (as an environment variable gives them);
- int: an integer or a whole float, or the text of one (never a bool);
- float: a number or its text (never a bool), returned as float;
- str: a string;
- tuple[X, ...]: a list of any length; tuple[X, Y]: a list of exactly that many; each item
  coerced as X.
Every refusal reads "{source}: {key} must be {what}, got {key}={value!r}"."""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, Mapping

from gaitpref.errors import ConfigError

OFF = frozenset({"off", "0", "false", "no"})
ON = frozenset({"on", "1", "true", "yes"})


def _bool(value: Any) -> bool:
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text in OFF:
        return False
    if text in ON:
        return True
    raise ValueError


def _int(value: Any) -> int:
    if isinstance(value, bool):
        raise ValueError
    if isinstance(value, str):
        try:
            return int(value)
        except ValueError:
            value = float(value)  # "3.0": a whole float's text
    if isinstance(value, float):
        if not value.is_integer():
            raise ValueError
        return int(value)
    if isinstance(value, int):
        return value
    raise ValueError


def _float(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ValueError
    return float(value)


def _str(value: Any) -> str:
    if not isinstance(value, str):
        raise ValueError
    return value


_SCALARS = {bool: (_bool, "true or false"), int: (_int, "an integer"), float: (_float, "a number"),
            str: (_str, "a string")}
_PLURAL = {bool: "true or false values", int: "integers", float: "numbers", str: "strings"}


def coerce(value: Any, kind: Any, key: str, source: str) -> Any:
    """`value` as a field declared `kind` (see the module's rules); ConfigError if it is not."""
    if kind in _SCALARS:
        convert, what = _SCALARS[kind]
    elif typing.get_origin(kind) is tuple:
        args = typing.get_args(kind)
        item = args[0]
        size = None if len(args) == 2 and args[1] is Ellipsis else len(args)
        what = f"a list of {_PLURAL[item]}" + ("" if size is None else f" ({size} of them)")

        def convert(v):
            if not isinstance(v, (list, tuple)) or (size is not None and len(v) != size):
                raise ValueError
            return tuple(_SCALARS[item][0](x) for x in v)
    else:
        raise TypeError(f"no coercion for fields of type {kind!r}")
    try:
        return convert(value)
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"{source}: {key} must be {what}, got {key}={value!r}") from None


def section(doc: Mapping[str, Any], name: str, source: str) -> dict[str, Any]:
    """The table `[name]` of a read file (empty if absent)."""
    table = doc.get(name, {})
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: config section [{name}] must be a table")
    return table


def coerce_table(cls: type, table: Any, source: str, where: str = "") -> dict[str, Any]:
    """The fields `table` sets of the dataclass `cls`, each coerced by its declared type;
    unknown keys refused. `where`: the dotted name of the table (empty: a file's top level)."""
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: config section [{where or 'top'}] must be a table")
    hints = typing.get_type_hints(cls)
    unknown = sorted(set(table) - {f.name for f in dataclasses.fields(cls)})
    if unknown:
        dotted = f"{where}.{unknown[0]}" if where else unknown[0]
        scope = f"[{where}]" if where else "top-level"
        raise ConfigError(f"{source}: unknown config key {dotted!r} (unknown {scope} keys: "
                          f"{', '.join(unknown)})")
    # a field that is a dataclass is a table of its own: build reads it
    return {name: value if dataclasses.is_dataclass(hints[name])
            else coerce(value, hints[name], f"{where}.{name}" if where else name, source)
            for name, value in table.items()}


def build(defaults: Any, table: Any, source: str, where: str = "") -> Any:
    """`defaults` (a dataclass instance) with the fields `table` sets (coerce_table); fields
    that are dataclasses are tables of their own, read the same way."""
    values = coerce_table(type(defaults), table, source, where)
    for name, value in values.items():
        default = getattr(defaults, name)
        if dataclasses.is_dataclass(default):
            values[name] = build(default, value, source, f"{where}.{name}" if where else name)
    return dataclasses.replace(defaults, **values)
