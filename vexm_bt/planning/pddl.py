"""Read PDDL with unified-planning, with errors a user can act on, and ground actions."""

from __future__ import annotations

import re
from pathlib import Path

import unified_planning.model as upm
from unified_planning.environment import get_environment
from unified_planning.io import PDDLReader

from vexm_bt.atoms import Atom, Literal
from vexm_bt.errors import PlanningError, VexmError
from vexm_bt.planning import adl, pddl_files

get_environment().credits_stream = None  # the engines' banners would pollute --json output

_LINE = re.compile(r"line:?\s*(\d+)")


def read_problem(domain: str | Path, problem: str | Path) -> upm.Problem:
    """Parse a domain and problem file; a missing file or a syntax error is a VexmError."""
    domain, problem = Path(domain), Path(problem)
    for path in (domain, problem):
        if not path.is_file():
            raise VexmError("file not found", source=str(path), fix="give the path of an existing PDDL file")
    domain_text, problem_text = pddl_files.read_pair(domain, problem)  # bounded, strict UTF-8, same domain
    try:
        parsed = PDDLReader().parse_problem_string(domain_text, problem_text)
    except Exception as exc:  # the reader raises SyntaxError, pyparsing errors and UP errors alike
        # Its messages rarely say which file they are about: parse the domain alone to know.
        try:
            PDDLReader().parse_problem_string(domain_text)
        except Exception as domain_exc:
            raise _syntax_error(domain_exc, domain) from None
        raise _syntax_error(exc, problem) from None
    check_supported(parsed, domain)
    check_goal(parsed, problem)
    return parsed


def _syntax_error(exc: Exception, source: Path) -> VexmError:
    """Turn a reader exception about ``source`` into one line naming the file and the line."""
    text = " ".join(str(exc).split())
    match = _LINE.search(text)
    line = int(match.group(1)) if match else None
    if line is None and hasattr(exc, "lineno"):
        line = exc.lineno
    message = re.sub(r"Error from line:.*$", "", text).strip() or type(exc).__name__
    return VexmError(
        f"PDDL error: {message[:200]}",
        source=str(source),
        line=line,
        fix="correct the PDDL at that place (check parentheses, types and names)",
    )


def check_supported(problem: upm.Problem, source: Path) -> None:
    """Refuse what the plan parser cannot turn into ground literals; ADL is read in a state (adl.py)."""
    unsupported = {
        "CONTINUOUS_TIME": "durative actions",
        "DISCRETE_TIME": "durative actions",
        "NUMERIC_FLUENTS": "numeric fluents",
        "INT_FLUENTS": "numeric fluents",
        "REAL_FLUENTS": "numeric fluents",
        "DERIVED_FLUENTS": "derived predicates",
        "HIERARCHICAL": "hierarchical tasks",
    }
    features = set(problem.kind.features)
    for feature, words in unsupported.items():
        if feature in features:
            raise PlanningError(
                f"unsupported PDDL feature: {words}",
                source=str(source),
                fix="use STRIPS or ADL (conditional effects, quantifiers, disjunctions) with typing, equality or action costs",
            )


def check_goal(problem: upm.Problem, source: Path) -> None:
    """A goal is checked by looking: it must ground to one conjunction of literals."""
    try:
        goal_literals(problem)
    except PlanningError as exc:
        raise PlanningError(exc.message, source=str(source), fix=exc.fix) from None


def node_to_literals(node, binding: dict[str, str]) -> list[Literal]:
    """Flatten a conjunction of (negated) fluent atoms into literals, parameters bound."""
    if node.is_and():
        out: list[Literal] = []
        for arg in node.args:
            out.extend(node_to_literals(arg, binding))
        return out
    if node.is_not():
        return [Literal(lit.atom, not lit.positive) for lit in node_to_literals(node.arg(0), binding)]
    if node.is_fluent_exp():
        return [Literal(Atom(node.fluent().name, tuple(_name(a, binding) for a in node.args)), True)]
    if node.is_bool_constant():
        return []
    if node.is_equals():
        left, right = (_name(a, binding) for a in node.args)
        return [Literal(Atom("=", (left, right)), True)]
    raise PlanningError(f"unsupported condition {node}", fix="use conjunctions of (negated) atoms")


def _name(arg, binding: dict[str, str]) -> str:
    if arg.is_parameter_exp():
        return binding[arg.parameter().name]
    if arg.is_object_exp():
        return arg.object().name
    raise PlanningError(f"unsupported argument {arg}", fix="use objects and parameters only")


def ground_action(action: upm.InstantaneousAction, args: tuple[str, ...]) -> tuple[list[Literal], list[Literal]]:
    """The ground preconditions and effects of an action applied to ``args``."""
    binding = {p.name: a for p, a in zip(action.parameters, args)}
    pre: list[Literal] = []
    for cond in action.preconditions:
        pre.extend(node_to_literals(cond, binding))
    effects: list[Literal] = []
    for eff in action.effects:
        if not eff.fluent.type.is_bool_type():
            continue  # total-cost increments: the planner uses them, the world has no cost
        value = eff.value
        if not value.is_bool_constant():
            raise PlanningError(f"unsupported effect {eff}", fix="assign true or false")
        (lit,) = node_to_literals(eff.fluent, binding)
        effects.append(Literal(lit.atom, value.bool_constant_value()))
    return pre, effects


def initial_atoms(problem: upm.Problem) -> frozenset[Atom]:
    """The atoms true in the problem's initial state (closed world)."""
    atoms = set()
    for fluent_exp, value in problem.explicit_initial_values.items():
        if fluent_exp.fluent().type.is_bool_type() and value.is_true():
            atoms.add(Atom(fluent_exp.fluent().name, tuple(a.object().name for a in fluent_exp.args)))
    return frozenset(atoms)


def goal_literals(problem: upm.Problem) -> list[Literal]:
    """The goal's ground literals; a universally quantified goal is grounded over the objects."""
    out: list[Literal] = []
    grounder = None
    for goal in problem.goals:
        try:
            out.extend(node_to_literals(goal, {}))
        except PlanningError:
            grounder = grounder or adl.Grounder(problem)
            out.extend(grounder.conjunction(goal))
    return out
