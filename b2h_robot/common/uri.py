"""Parsing of source and sink URIs: ``scheme:PATH?key=value&...`` and ``scheme://HOST:PORT?...``.

Every query parameter is declared with a type, a default and optionally the range it must lie in; an
unknown key, a key given twice, a value that does not parse or one outside its range raises :class:`UriError`
naming the URI, the key, the value and what is allowed.  :class:`UriError` is a
:class:`~b2h_robot.common.validate.ConfigError`: URIs and configuration files fail the same way.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from types import ModuleType
from typing import Any
from urllib.parse import parse_qsl, unquote

from b2h_robot.common.validate import ConfigError

__all__ = ["UriError", "ParsedUri", "parse_uri", "parse_host_port", "uri_value_errors", "scheme_module"]


class UriError(ConfigError):
    """A source or sink URI that cannot be used; the message names the part at fault."""


@dataclass(frozen=True)
class ParsedUri:
    uri: str
    scheme: str
    rest: str  # everything between ``scheme:`` (or ``scheme://``) and ``?``
    params: dict[str, Any]


def _convert(uri: str, key: str, raw: str, kind: type) -> Any:
    try:
        if kind is bool:
            low = raw.strip().lower()
            if low in ("1", "true", "yes", "on"):
                return True
            if low in ("0", "false", "no", "off"):
                return False
            raise ValueError
        if kind is int:
            return int(raw)
        if kind is float:
            v = float(raw)
            if not math.isfinite(v):
                raise ValueError
            return v
        return kind(raw)
    except ValueError:
        words = {bool: "true or false", int: "an integer", float: "a finite number"}.get(kind, kind.__name__)
        raise UriError(f"{uri}: parameter {key!r} must be {words}, got {raw!r}") from None


def parse_uri(uri: str, scheme: str, params: dict[str, tuple]) -> ParsedUri:
    """Split ``uri`` of the given scheme; ``params`` maps key -> ``(type, default)`` or, for a number that
    must lie in a closed range, ``(type, default, (lo, hi))``."""
    if not isinstance(uri, str) or ":" not in uri:
        raise UriError(f"{uri!r}: expected '{scheme}:...'")
    got, _, tail = uri.partition(":")
    if got.lower() != scheme:
        raise UriError(f"{uri}: expected scheme {scheme!r}, got {got!r}")
    if tail.startswith("//"):
        tail = tail[2:]
    rest, _, query = tail.partition("?")
    values = {k: spec[1] for k, spec in params.items()}
    seen: dict[str, str] = {}
    for key, raw in parse_qsl(query, keep_blank_values=True):
        if key not in params:
            raise UriError(f"{uri}: unknown parameter {key!r}; known: {sorted(params)}")
        if key in seen:
            # No parameter takes several values by repetition (a list is comma-separated, ``hands=a,b``): a repeat
            # is a mistake, and letting the last one win would silently drive or record something not meant.
            raise UriError(f"{uri}: parameter {key!r} given twice ({seen[key]!r}, then {raw!r}); give it once")
        seen[key] = raw
        v = _convert(uri, key, raw, params[key][0])
        if len(params[key]) > 2:
            lo, hi = params[key][2]
            if not lo <= v <= hi:
                raise UriError(f"{uri}: parameter {key!r} must be in [{lo:g}, {hi:g}], got {v!r}")
        values[key] = v
    return ParsedUri(uri=uri, scheme=scheme, rest=unquote(rest), params=values)


def parse_host_port(uri: str, rest: str, default_host: str, default_port: int) -> tuple[str, int]:
    """``HOST:PORT``, ``HOST``, ``:PORT`` or empty -> (host, port) with the defaults filled in."""
    host, sep, port_s = rest.rpartition(":") if ":" in rest else (rest, "", "")
    host = host or default_host
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not sep:
        return host, default_port
    try:
        port = int(port_s)
    except ValueError:
        raise UriError(f"{uri}: port must be an integer, got {port_s!r}") from None
    if not 0 <= port <= 65535:
        raise UriError(f"{uri}: port must be in 0..65535, got {port}")
    return host, port


@contextmanager
def uri_value_errors(uri: str) -> Iterator[None]:
    """Inside, a ValueError (a bad setting found while building from ``uri``) becomes a UriError naming the URI;
    a UriError passes unchanged."""
    try:
        yield
    except UriError:
        raise
    except ValueError as exc:
        raise UriError(f"{uri}: {exc}") from exc


def scheme_module(uri: str, what: str, schemes: dict[str, str]) -> ModuleType:
    """The module (imported now) that builds ``what`` (``"source"``, ``"sink"``) URIs of ``uri``'s scheme;
    ``schemes`` maps scheme -> module name."""
    if not isinstance(uri, str) or ":" not in uri:
        raise UriError(f"{what} URI {uri!r}: expected SCHEME:..., schemes: {sorted(schemes)}")
    scheme = uri.split(":", 1)[0].lower()
    if scheme not in schemes:
        raise UriError(f"{what} URI {uri!r}: unknown scheme {scheme!r}; known: {sorted(schemes)}")
    try:
        return importlib.import_module(schemes[scheme])
    except ModuleNotFoundError as e:
        if e.name and e.name.startswith("b2h_robot"):
            raise UriError(
                f"{what} URI {uri!r}: the {scheme!r} {what} is not available in this build ({e.name})"
            ) from None
        raise
