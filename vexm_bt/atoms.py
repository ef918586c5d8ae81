"""Ground atoms and literals: the currency between planner, worlds and checks."""

from __future__ import annotations

import re
from typing import NamedTuple

from vexm_bt.errors import VexmError

_TOKEN = re.compile(r"\(|\)|[^\s()]+")
_CONNECTIVES = frozenset({"not", "and", "or", "imply", "forall", "exists", "when"})


class Atom(NamedTuple):
    """A ground atom such as ``(on spraybottle table)``."""

    predicate: str
    args: tuple[str, ...]

    def __str__(self) -> str:
        return "(" + " ".join((self.predicate, *self.args)) + ")"

    def mentions(self, name: str) -> bool:
        return name in self.args


class Literal(NamedTuple):
    """An atom that must hold (``positive``) or must not hold (a delete effect, a negative precondition)."""

    atom: Atom
    positive: bool = True

    def __str__(self) -> str:
        return str(self.atom) if self.positive else f"(not {self.atom})"


def parse_literal(text: str) -> Literal:
    """Parse ``(on x table)`` or ``(not (on x table))``; also accepts ``on(x, table)``."""
    tokens = _TOKEN.findall(text.replace(",", " ").lower())
    if tokens and tokens[0] != "(" and len(tokens) >= 3 and tokens[1] == "(":
        # functional notation on(x, table) -> (on x table)
        tokens = ["(", tokens[0], *tokens[2:]]
    positive = True
    if tokens[:3] == ["(", "not", "("] and tokens[-2:] == [")", ")"]:
        positive, tokens = False, tokens[2:-1]
    if (
        len(tokens) < 3
        or tokens[0] != "("
        or tokens[-1] != ")"
        or "(" in tokens[1:]
        or ")" in tokens[1:-1]
        or tokens[1] in _CONNECTIVES  # "(not on x t)": a keyword is never a predicate
    ):
        raise VexmError(f"malformed atom {text!r}", fix="write an atom as (predicate arg1 arg2), e.g. (on cup table)")
    return Literal(Atom(tokens[1], tuple(tokens[2:-1])), positive)


def parse_atom(text: str) -> Atom:
    """Parse a positive atom; a negated one is an error."""
    literal = parse_literal(text)
    if not literal.positive:
        raise VexmError(f"expected a positive atom, got {text!r}", fix="drop the (not ...)")
    return literal.atom
