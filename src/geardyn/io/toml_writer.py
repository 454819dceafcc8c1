"""A small TOML writer for geardyn's own config documents.

The standard library reads TOML (:mod:`tomllib`) but cannot write it, and the documents we
write (resolved configs, round trips in the tests) use a handful of shapes only: scalars,
arrays of numbers (also nested, for matrices), tables, arrays of tables and arrays of
inline tables. ``tomllib.loads(dumps(doc)) == doc`` holds for every such document whose
floats are finite or ``inf``/``nan`` (compared as floats).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def dumps(doc: Mapping[str, Any]) -> str:
    """TOML text of ``doc`` (a mapping of str keys to TOML-representable values)."""
    lines: list[str] = []
    _table(lines, (), doc, in_array=False)
    return "\n".join(lines).strip("\n") + "\n"


def _table(lines: list[str], prefix: tuple[str, ...], table: Mapping[str, Any],
           *, in_array: bool) -> None:
    """Emit the plain key/values of ``table``, then its sub-tables and arrays of tables."""
    subtables: list[tuple[str, Mapping[str, Any]]] = []
    arrays: list[tuple[str, Sequence[Mapping[str, Any]]]] = []
    for key, value in table.items():
        if isinstance(value, Mapping):
            subtables.append((key, value))
        elif _is_table_array(value) and not in_array:
            # lists of tables directly in a plain table read best as [[a.b]] blocks; inside
            # an array-of-tables element they stay inline (``offset = [{harmonic = 0}]``)
            arrays.append((key, value))
        else:
            lines.append(f"{_key(key)} = {_value(value)}")
    for key, sub in subtables:
        path = (*prefix, key)
        lines.extend(["", f"[{'.'.join(map(_key, path))}]"])
        _table(lines, path, sub, in_array=False)
    for key, items in arrays:
        path = (*prefix, key)
        for item in items:
            lines.extend(["", f"[[{'.'.join(map(_key, path))}]]"])
            _table(lines, path, item, in_array=True)


def _is_table_array(value: Any) -> bool:
    return (isinstance(value, Sequence) and not isinstance(value, str | bytes) and len(value) > 0
            and all(isinstance(v, Mapping) for v in value))


def _key(key: str) -> str:
    return key if _BARE_KEY.match(key) else json.dumps(key)


def _value(value: Any) -> str:
    """Inline TOML for a scalar, an array or an inline table."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)  # shortest text that reads back to the same float
    if isinstance(value, str):
        return json.dumps(value)  # JSON string escapes are valid TOML basic-string escapes
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, Sequence):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if hasattr(value, "tolist"):  # numpy scalars and arrays
        return _value(value.tolist())
    raise TypeError(f"cannot write {type(value).__name__} as TOML: {value!r}")
