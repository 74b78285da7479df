"""The one validation mechanism of every configuration file: reading TOML, and the fields in it.

Every error names the file (or URI), the field (dotted path), the offending value and what is
allowed: ``configs/x.toml: field 'node.rate_hz': must be a number of Hz in [30, 120], got 500``.
:class:`Fields` is used by the node config (:mod:`b2h_robot.node.config`), the hand profiles
(:mod:`b2h_robot.profiles.hand`) and the arm profiles (:mod:`b2h_robot.sources.arm_profile`); URIs go
through :func:`b2h_robot.common.uri.parse_uri`, whose :class:`~b2h_robot.common.uri.UriError` is a
:class:`ConfigError` too.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

try:  # Python 3.11+
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

__all__ = ["ConfigError", "Fields", "read_toml", "REQUIRED"]


class ConfigError(ValueError):
    """A configuration that cannot be used; the message names the file, the field and the value."""


#: ``default`` of :meth:`Fields.get` for a field that must be present
REQUIRED: Any = ...
_NO_VALUE = object()


def read_toml(path: str | Path, error: type[ConfigError] = ConfigError) -> dict[str, Any]:
    """Parse a TOML file; a missing file or a syntax error raises ``error`` naming it."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{path}: file not found") from None
    except OSError as e:
        raise error(f"{path}: cannot read ({e})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{path}: not valid TOML ({e})") from None


def _type_name(typ: type | tuple[type, ...]) -> str:
    return typ.__name__ if isinstance(typ, type) else " or ".join(t.__name__ for t in typ)


class Fields:
    """Reads fields out of one parsed TOML document; errors are ``error`` instances naming ``where``."""

    def __init__(self, where: str | Path, error: type[ConfigError] = ConfigError):
        self.where = str(where)
        self.error = error

    def fail(self, fld: str, msg: str, value: Any = _NO_VALUE) -> ConfigError:
        """The error for field ``fld``: ``msg`` says what is wrong or allowed; ``value`` is what was found."""
        if isinstance(value, np.generic):  # a value read out of an array: 5.0, not np.float64(5.0)
            value = value.item()
        got = "" if value is _NO_VALUE else f", got {value!r}"
        return self.error(f"{self.where}: field '{fld or '<top level>'}': {msg}{got}")

    def get(self, table: dict, key: str, prefix: str, typ: type | tuple[type, ...], default: Any = REQUIRED, *,
            what: str | None = None) -> Any:  # fmt: skip
        """``table[key]`` checked against ``typ`` (an int is accepted for float and converted; a bool is not a
        number; a float must be finite); ``default`` when absent (:data:`REQUIRED`: an error).  ``what``
        replaces the "expected TYPE" of the message with a description of the allowed values."""
        fld = f"{prefix}.{key}" if prefix else key
        if key not in table:
            if default is REQUIRED:
                raise self.fail(fld, "required field is missing")
            return default
        v = table[key]
        if typ is float and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        bool_ok = typ is bool or (isinstance(typ, tuple) and bool in typ)
        if (isinstance(v, bool) and not bool_ok) or not isinstance(v, typ):
            raise self.fail(fld, what or f"expected {_type_name(typ)}", v)
        if isinstance(v, float) and not math.isfinite(v):
            raise self.fail(fld, what or "must be finite", v)
        return v

    def unknown(self, table: dict, allowed: Iterable[str], prefix: str) -> None:
        """An error for the first key of ``table`` that is not in ``allowed``."""
        allowed = set(allowed)
        for k in table:
            if k not in allowed:
                fld = f"{prefix}.{k}" if prefix else k
                raise self.fail(fld, f"unknown field; allowed: {sorted(allowed)}", table[k])

    def one_of(self, fld: str, value: Any, choices: Iterable[Any]) -> Any:
        choices = tuple(choices)
        if value not in choices:
            raise self.fail(fld, f"must be one of {choices}", value)
        return value

    def in_range(self, fld: str, value: float, lo: float, hi: float, unit: str = "") -> float:
        if not lo <= value <= hi:
            raise self.fail(fld, f"must be in [{lo:g}, {hi:g}]{unit and ' ' + unit}", value)
        return value
