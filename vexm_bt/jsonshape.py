"""The shape of JSON read back from a run or experiment folder: which fields, of which types.

The readers (``vexm replay``, ``vexm report``, an experiment's resume) check a record here once,
so that the code after them can index it without guarding every access; a bad field is one
message naming it, which the caller turns into a one-line error with the file and the line.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from typing import Any


@dataclasses.dataclass(frozen=True)
class Kind:
    """A JSON value's expected type: a test and the words that name it in an error."""

    test: Callable[[Any], bool]
    what: str

    def __call__(self, value: Any) -> bool:
        return self.test(value)


def _number(v: Any) -> bool:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    try:
        return math.isfinite(v)  # NaN, Infinity and ints past a float's range are no timestamps or probabilities
    except OverflowError:
        return False


def list_of(kind: Kind, what: str) -> Kind:
    return Kind(lambda v: isinstance(v, list) and all(kind(x) for x in v), what)


def object_of(kind: Kind, what: str) -> Kind:
    return Kind(lambda v: isinstance(v, dict) and all(kind(x) for x in v.values()), what)


def optional(kind: Kind) -> Kind:
    return Kind(lambda v: v is None or kind(v), f"{kind.what} or null")


NUMBER = Kind(_number, "a finite number")
INT = Kind(lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer")
COUNT = Kind(lambda v: INT(v) and v >= 0, "an integer of at least 0")
BOOL = Kind(lambda v: isinstance(v, bool), "true or false")
STR = Kind(lambda v: isinstance(v, str), "a string")
LIST = Kind(lambda v: isinstance(v, list), "a list")
OBJECT = Kind(lambda v: isinstance(v, dict), "an object")
STRS = list_of(STR, "a list of strings")
PROBABILITY = Kind(lambda v: _number(v) and 0.0 <= v <= 1.0, "a probability")


def shown(value: Any, limit: int = 30) -> str:
    """A value as short JSON text for an error line (as the file spells it: null, true)."""
    if isinstance(value, int) and abs(value) >= 10**limit:
        return "a huge integer"
    try:
        text = json.dumps(value)
    except (TypeError, ValueError, RecursionError):
        text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def problem(record: dict[str, Any], required: dict[str, Kind], optional_fields: dict[str, Kind] | None = None) -> str | None:
    """What is wrong with ``record`` ("without x", "whose 'x' is ..."), or None when nothing is."""
    missing = [k for k in required if k not in record]
    if missing:
        return f"without {', '.join(missing)}"
    for name, kind in {**required, **(optional_fields or {})}.items():
        if name in record and not kind(record[name]):
            return f"whose {name!r} is {shown(record[name])}, expected {kind.what}"
    return None
