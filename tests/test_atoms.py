"""Tests for vexm_bt.atoms: ground atoms and literals as the user writes them."""

from __future__ import annotations

import pytest

from vexm_bt.atoms import Atom, Literal, parse_atom, parse_literal
from vexm_bt.errors import VexmError


@pytest.mark.parametrize(
    "text",
    ["(on cup table)", "  (on   cup\ttable)  ", "(ON Cup TABLE)", "on(cup, table)", "on(cup,table)", "on (cup table)"],
)
def test_positive_forms(text):
    assert parse_literal(text) == Literal(Atom("on", ("cup", "table")), True)


@pytest.mark.parametrize("text", ["(not (on cup table))", "(not(on cup table))", "( not ( on cup table ) )"])
def test_negated_form(text):
    literal = parse_literal(text)
    assert literal.positive is False
    assert literal.atom == Atom("on", ("cup", "table"))


def test_zero_and_one_argument_atoms():
    assert parse_literal("(handempty)") == Literal(Atom("handempty", ()), True)
    assert parse_literal("(clear toolbox)").atom.args == ("toolbox",)


def test_str_round_trips():
    for text in ("(on cup table)", "(not (holding robot cup))", "(handempty)"):
        assert str(parse_literal(text)) == text


def test_atom_helpers():
    atom = Atom("holding", ("robot", "cup"))
    assert str(atom) == "(holding robot cup)"
    assert atom.mentions("cup") and not atom.mentions("table")


@pytest.mark.parametrize(
    "text",
    [
        "",
        "   ",
        "()",
        "on cup table",
        "(on cup table",
        "on cup table)",
        "((on cup table))",
        "(on (cup) table)",
        "(not (on cup table)",
        "(not on cup table)",
        "(on cup table) (on cup shelf)",
        ")on cup table(",
        "on(cup, table",
    ],
)
def test_malformed_atoms_raise(text):
    with pytest.raises(VexmError) as info:
        parse_literal(text)
    assert "malformed atom" in str(info.value)
    assert info.value.fix  # the message says how to write it


def test_parse_atom_refuses_negation():
    assert parse_atom("(on cup table)") == Atom("on", ("cup", "table"))
    with pytest.raises(VexmError, match="positive atom"):
        parse_atom("(not (on cup table))")
