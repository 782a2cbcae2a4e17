"""A small TOML writer for the missions a campaign generates (the standard library reads TOML
but does not write it).

It writes what :mod:`tomllib` reads back to an equal value: tables of strings, booleans,
integers, floats (``repr``: the exact double), date-times, dates and times, lists, nested tables
and arrays of tables.
"""

from __future__ import annotations

import datetime as dt
import math
import re
from collections.abc import Mapping
from typing import Any

#: A bare key, the whole of it (``$`` would also match before a final newline).
_BARE = re.compile(r"[A-Za-z0-9_-]+")


def _string(s: str) -> str:
    """A TOML basic string: quote and backslash escaped, control characters (U+0000–U+001F,
    U+007F) as ``\\uXXXX``, every other character as itself (a JSON escape of a character
    beyond U+FFFF is a surrogate pair, which TOML refuses)."""
    body = "".join(f"\\u{ord(c):04x}" if ord(c) < 0x20 or ord(c) == 0x7F
                   else "\\" + c if c in '"\\' else c for c in s)
    return f'"{body}"'


def _key(k: str) -> str:
    return k if _BARE.fullmatch(k) else _string(k)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, dt.datetime | dt.date | dt.time):  # TOML's date-times are RFC 3339's
        return v.isoformat()
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} {v!r} as TOML")


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, Mapping) for x in v)


def _table(out: list[str], path: str, tab: Mapping[str, Any]) -> None:
    scalars = [(k, v) for k, v in tab.items()
               if not isinstance(v, Mapping) and not _is_table_array(v)]
    for k, v in scalars:
        out.append(f"{_key(k)} = {_value(v)}")
    for k, v in tab.items():
        sub = f"{path}.{_key(k)}" if path else _key(k)
        if isinstance(v, Mapping):
            out.append("")
            out.append(f"[{sub}]")
            _table(out, sub, v)
        elif _is_table_array(v):
            for item in v:
                out.append("")
                out.append(f"[[{sub}]]")
                _table(out, sub, item)


def dumps(doc: Mapping[str, Any], header: str = "") -> str:
    """``doc`` as TOML text, after ``header`` (each of its lines written as a comment)."""
    out = [f"# {line}".rstrip() for line in header.splitlines()]
    _table(out, "", doc)
    return "\n".join(out).lstrip("\n") + "\n"


__all__ = ["dumps"]
