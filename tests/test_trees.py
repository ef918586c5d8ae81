"""YAML task trees: the schema, parameters, and one-line errors that name the file and the line."""

from __future__ import annotations

import textwrap
from pathlib import Path

import py_trees
import pytest

from vexm_bt import trees
from vexm_bt.atoms import parse_literal
from vexm_bt.bt.behaviours import Check, Execute, Search
from vexm_bt.bt.plan_node import PlanNode
from vexm_bt.errors import TreeError, VexmError
from vexm_bt.planning.session import PlanningSession
from vexm_bt.trees import NODE_TYPES, load_tree, parse_params

ROOT = Path(__file__).resolve().parents[1]
LAB = ROOT / "domains" / "pddl" / "lab"
HEADER = f"""\
domain: {LAB / "domain.pddl"}
problem: {LAB / "problems" / "bring-cup-table.pddl"}
"""


_SESSIONS: dict[tuple, PlanningSession] = {}


@pytest.fixture(autouse=True)
def shared_sessions(monkeypatch):
    """Read each PDDL pair once for the whole module: these tests are about the YAML."""

    def session(domain, problem, **kwargs):
        key = (str(domain), str(problem), tuple(sorted(kwargs.items())))
        if key not in _SESSIONS:
            _SESSIONS[key] = PlanningSession(domain, problem, **kwargs)
        return _SESSIONS[key]

    monkeypatch.setattr(trees, "PlanningSession", session)


def write(tmp_path: Path, text: str, name: str = "tree.yaml", header: bool = True) -> Path:
    path = tmp_path / name
    path.write_text((HEADER if header else "") + textwrap.dedent(text))
    return path


def line_of(path: Path, needle: str) -> int:
    return next(i for i, line in enumerate(path.read_text().splitlines(), 1) if needle in line)


def fails_at(path: Path, needle: str | None, words: str, params=None, line: int | None = None, where: Path | None = None):
    """Loading fails with a one-line error naming ``where`` (default: the file) and the line of ``needle``."""
    with pytest.raises(VexmError) as info:
        load_tree(path, params)
    error = info.value
    assert isinstance(error, TreeError) or type(error) is VexmError
    assert error.source == str(where or path)
    expected = line if line is not None else line_of(where or path, needle)
    assert error.line == expected, str(error)
    assert words in error.message, str(error)
    text = str(error)
    assert "\n" not in text
    assert text.startswith(f"{where or path}:{expected}: ")
    return error


# ---------------------------------------------------------------- every node type builds


def test_every_node_type_builds(tmp_path):
    write(
        tmp_path,
        """\
        params:
          thing: {default: spanner}
        root:
          check: {atoms: "(on {thing} table)"}
        """,
        name="inner.yaml",
    )
    path = write(
        tmp_path,
        """\
        name: everything
        params:
          object: {default: cup, choices: [cup, hammer]}
        root:
          sequence:
            name: all of them
            memory: false
            children:
              - selector:
                  children:
                    - check: {atoms: ["(on {object} table)", "(not (holding robot {object}))"], name: look}
                    - search: {object: "{object}"}
              - parallel:
                  policy: one
                  children:
                    - check: {atoms: "(closeto robot door)"}
                    - check: {atoms: "(empty toolbox)"}
              - plan: {goal: "(holding robot {object})", planner: pyperplan}
              - plan: "put the {object} away in the toolbox"
              - plan: {task: "give the {object} to the person"}
              - action: {action: approach, args: [robot, toolbox, table]}
              - retry:
                  attempts: 2
                  child: {check: {atoms: "(closeto robot table)"}}
              - timeout:
                  seconds: 1.5
                  child: {search: {object: hammer, name: find it}}
              - include: {file: inner.yaml, params: {thing: "{object}"}}
        """,
    )
    loaded = load_tree(path)
    assert loaded.name == "everything"
    assert loaded.params == {"object": "cup"}
    root = loaded.root
    assert isinstance(root, py_trees.composites.Sequence) and root.name == "all of them" and root.memory is False
    kinds = [type(c) for c in root.children]
    assert kinds[:2] == [py_trees.composites.Selector, py_trees.composites.Parallel]
    assert kinds[6:8] == [py_trees.decorators.Retry, py_trees.decorators.Timeout]
    selector, parallel = root.children[0], root.children[1]
    assert isinstance(selector.children[0], Check) and selector.children[0].name == "look"
    assert [str(x) for x in selector.children[0].literals] == ["(on cup table)", "(not (holding robot cup))"]
    assert isinstance(selector.children[1], Search) and selector.children[1].target == "cup"
    assert isinstance(parallel.policy, py_trees.common.ParallelPolicy.SuccessOnOne)

    goal_plan = root.children[2]
    (node,) = [n for n in goal_plan.iterate() if isinstance(n, PlanNode)]
    assert node.plan.planner == "pyperplan"
    assert [str(g) for g in node.goal] == ["(holding robot cup)"]
    assert root.children[3].name == "task: put the cup away in the toolbox"  # the shorthand
    assert root.children[4].name == "task: give the cup to the person"
    put_away = [n for n in root.children[3].iterate() if isinstance(n, PlanNode)]
    assert "(inside cup toolbox)" in [str(g) for n in put_away for g in n.goal]
    give = [n for n in root.children[4].iterate() if isinstance(n, PlanNode)]
    assert [str(g) for n in give for g in n.goal][-1] == "(free robot robothand)"
    # plans are compiled in document order, each from the state the previous ones lead to
    assert parse_literal("(inside cup toolbox)").atom in give[0].plan.states[0]
    assert "lift" in [s.action for n in give for s in n.plan.steps]
    action = root.children[5]
    assert isinstance(action, PlanNode) and action.name == "action approach(robot, toolbox, table)"
    assert [n.step.name for n in action.iterate() if isinstance(n, Execute)] == ["approach(robot, toolbox, table)"]
    assert root.children[6].name == "retry x2"
    assert root.children[7].name == "timeout 1.5s" and root.children[7].children[0].name == "find it"
    included = root.children[8]
    assert isinstance(included, Check) and [str(x) for x in included.literals] == ["(on cup table)"]
    assert set(NODE_TYPES) == {
        "sequence",
        "selector",
        "parallel",
        "plan",
        "action",
        "check",
        "search",
        "retry",
        "timeout",
        "include",
    }


def test_shipped_trees_build():
    loaded = load_tree(ROOT / "trees" / "bring_object.yaml", {"object": "hammer", "source": "shelf"})
    assert loaded.session.problem_path.name == "bring-hammer-shelf.pddl"
    assert loaded.root.name == "bring hammer from the shelf"
    assert loaded.params == {"object": "hammer", "source": "shelf"}
    loaded = load_tree(ROOT / "trees" / "put_away.yaml", {"object": "spanner"})
    goals = [str(g) for n in loaded.root.iterate() if isinstance(n, PlanNode) for g in n.goal]
    assert "(inside spanner toolbox)" in goals and goals[-1] == "(free robot robothand)"


# ---------------------------------------------------------------- parameters


def test_param_overrides_and_defaults(tmp_path):
    path = write(
        tmp_path,
        """\
        params:
          object: {default: cup, choices: [cup, hammer]}
          place: table
        root:
          check: {atoms: "(on {object} {place})"}
        """,
    )
    assert [str(x) for x in load_tree(path).root.literals] == ["(on cup table)"]
    loaded = load_tree(path, {"object": "hammer", "place": "shelf"})
    assert loaded.params == {"object": "hammer", "place": "shelf"}
    assert [str(x) for x in loaded.root.literals] == ["(on hammer shelf)"]


def test_parse_params():
    assert parse_params(["object=hammer", " source = shelf "]) == {"object": "hammer", "source": "shelf"}
    assert parse_params(None) == {}
    for bad in ("object", "=hammer", "object=", "object= "):
        with pytest.raises(VexmError, match="bad --param"):
            parse_params([bad])


def test_bad_parameter_value(tmp_path):
    path = write(
        tmp_path,
        """\
        params:
          object: {default: cup, choices: [cup, hammer]}
        root:
          check: {atoms: "(on {object} table)"}
        """,
    )
    error = fails_at(path, "object: {default", "parameter object='kettle' is not one of cup, hammer", {"object": "kettle"})
    assert "--param object=" in error.fix


def test_parameter_without_a_value(tmp_path):
    path = write(
        tmp_path,
        """\
        params:
          object: {choices: [cup, hammer]}
        root:
          check: {atoms: "(on {object} table)"}
        """,
    )
    fails_at(path, "object: {choices", "parameter 'object' has no value")


def test_unknown_parameter_given(tmp_path):
    path = write(
        tmp_path,
        """\
        params:
          object: cup
        root:
          check: {atoms: "(on {object} table)"}
        """,
    )
    fails_at(path, "params:", "unknown parameter 'colour'", {"colour": "red"})


def test_unknown_parameter_used(tmp_path):
    path = write(
        tmp_path,
        """\
        params:
          object: cup
        root:
          sequence:
            children:
              - check: {atoms: "(on {object} table)"}
              - check: {atoms: "(on {thing} table)"}
        """,
    )
    fails_at(path, "{thing}", "unknown parameter {thing}")


def test_unknown_parameter_in_a_path(tmp_path):
    path = tmp_path / "tree.yaml"
    path.write_text(
        f"domain: {LAB / 'domain.pddl'}\nproblem: {LAB / 'problems'}/bring-{{object}}-table.pddl\nroot:\n  check: {{atoms: '(on cup table)'}}\n"
    )
    fails_at(path, "problem:", "unknown parameter {object}")


# ---------------------------------------------------------------- errors: one line, the file, the line


def test_malformed_yaml(tmp_path):
    path = write(
        tmp_path,
        """\
        root:
          sequence:
            children:
              - check: {atoms: "(on cup table)"
              - check: {atoms: "(on cup shelf)"}
        """,
    )
    error = fails_at(path, None, "malformed YAML", line=line_of(path, "(on cup shelf)"))
    assert isinstance(error, TreeError)


def test_tab_indentation_is_malformed_yaml(tmp_path):
    path = write(tmp_path, "root:\n\tcheck: {atoms: '(on cup table)'}\n")
    fails_at(path, "\tcheck", "malformed YAML")


def test_unknown_node_type(tmp_path):
    path = write(
        tmp_path,
        """\
        root:
          sequence:
            children:
              - check: {atoms: "(on cup table)"}
              - fallback:
                  children: []
        """,
    )
    error = fails_at(path, "fallback:", "unknown node type 'fallback'")
    assert "selector" in error.fix


def test_unknown_field(tmp_path):
    path = write(
        tmp_path,
        """\
        root:
          sequence:
            children:
              - search:
                  object: cup
                  budget: 3
        """,
    )
    error = fails_at(path, "budget: 3", "search has no field 'budget'")
    assert "object" in error.fix


def test_missing_required_field(tmp_path):
    path = write(
        tmp_path,
        """\
        root:
          sequence:
            children:
              - check: {atoms: "(on cup table)"}
              - retry:
                  attempts: 3
        """,
    )
    fails_at(path, "- retry:", "retry needs a 'child' field")


def test_missing_top_level_key(tmp_path):
    path = write(tmp_path, "domain: x.pddl\nproblem: y.pddl\n", header=False)
    fails_at(path, None, "missing top-level key 'root'", line=1)


def test_unknown_top_level_key(tmp_path):
    path = write(tmp_path, "roots:\n  check: {atoms: '(on cup table)'}\n")
    fails_at(path, "roots:", "unknown top-level key 'roots'")


def test_unknown_object_in_an_atom(tmp_path):
    path = write(
        tmp_path,
        """\
        root:
          check:
            atoms:
              - (on cup table)
              - (on kettle table)
        """,
    )
    error = fails_at(path, "(on kettle table)", "unknown object 'kettle'")
    assert "cup" in error.fix


def test_ill_typed_goal_in_a_plan(tmp_path):
    path = write(
        tmp_path,
        """\
        root:
          plan:
            goal: (holding person toolbox)
        """,
    )
    fails_at(path, "(holding person toolbox)", "holding wants a item")


def test_malformed_atom(tmp_path):
    path = write(tmp_path, "root:\n  check: {atoms: 'on cup table'}\n")
    fails_at(path, "on cup table", "malformed atom")


def test_unknown_object_to_search(tmp_path):
    path = write(tmp_path, "root:\n  search:\n    object: kettle\n")
    fails_at(path, "object: kettle", "unknown object 'kettle'")


def test_task_sentence_that_is_no_task(tmp_path):
    path = write(tmp_path, 'root:\n  plan:\n    task: "colourless green ideas sleep furiously"\n')
    fails_at(path, "colourless", "could not map")


def test_plan_with_both_goal_and_task(tmp_path):
    path = write(tmp_path, "root:\n  plan:\n    goal: (holding robot cup)\n    task: bring the cup to the person\n")
    fails_at(path, "plan:", "exactly one of 'goal' or 'task'")


def test_bad_numbers_and_booleans(tmp_path):
    path = write(tmp_path, "root:\n  retry:\n    attempts: 0\n    child: {check: {atoms: '(on cup table)'}}\n")
    fails_at(path, "attempts: 0", "attempts must be a positive int")
    path = write(tmp_path, "root:\n  sequence:\n    memory: maybe\n    children: [{check: {atoms: '(on cup table)'}}]\n")
    fails_at(path, "memory: maybe", "memory must be true or false")
    path = write(tmp_path, "root:\n  sequence:\n    children: []\n")
    fails_at(path, "children: []", "children must be a non-empty list")


def test_unknown_action(tmp_path):
    path = write(tmp_path, "root:\n  action: {action: teleport, args: [robot]}\n")
    fails_at(path, "action: {action: teleport", "unknown action 'teleport'")


def test_unknown_parameter_passed_to_an_include(tmp_path):
    write(tmp_path, "params:\n  thing: {default: cup}\nroot:\n  check: {atoms: '(on {thing} table)'}\n", name="inner.yaml")
    path = write(
        tmp_path,
        """\
        root:
          include:
            file: inner.yaml
            params:
              thing: hammer
              colour: red
        """,
    )
    error = fails_at(path, "colour: red", "inner.yaml has no parameter 'colour'")
    assert "thing" in error.fix


def test_include_cycle(tmp_path):
    a = write(tmp_path, "root:\n  include: {file: b.yaml}\n", name="a.yaml")
    b = write(tmp_path, "root:\n  sequence:\n    children:\n      - include: {file: a.yaml}\n", name="b.yaml")
    with pytest.raises(TreeError) as info:
        load_tree(a)
    error = info.value
    assert "include cycle" in error.message
    assert error.source in (str(a), str(b))
    assert error.line == line_of(Path(error.source), "include:")
    assert "\n" not in str(error)


def test_include_of_itself(tmp_path):
    a = write(tmp_path, "root:\n  sequence:\n    children:\n      - include: {file: a.yaml}\n", name="a.yaml")
    fails_at(a, "include:", "include cycle")


def test_error_inside_an_included_file_names_that_file(tmp_path):
    inner = write(tmp_path, "root:\n  check:\n    atoms: (on kettle table)\n", name="inner.yaml")
    outer = write(tmp_path, "root:\n  include: {file: inner.yaml}\n")
    fails_at(outer, "(on kettle table)", "unknown object 'kettle'", where=inner)


def test_missing_included_file(tmp_path):
    path = write(tmp_path, "root:\n  include: {file: nowhere.yaml}\n")
    with pytest.raises(TreeError) as info:
        load_tree(path)
    assert info.value.source == str(tmp_path / "nowhere.yaml")
    assert "not found" in info.value.message


def test_missing_domain_file(tmp_path):
    path = tmp_path / "tree.yaml"
    path.write_text(
        f"name: t\ndomain: ../no/such/domain.pddl\nproblem: {LAB / 'problems' / 'bring-cup-table.pddl'}\nroot:\n  check: {{atoms: '(on cup table)'}}\n"
    )
    error = fails_at(path, "domain:", "domain file")
    assert "not found" in error.message


def test_missing_tree_file(tmp_path):
    with pytest.raises(TreeError) as info:
        load_tree(tmp_path / "nope.yaml")
    assert info.value.source == str(tmp_path / "nope.yaml")
    assert "not found" in info.value.message


def test_empty_tree_file(tmp_path):
    path = write(tmp_path, "", header=False)
    with pytest.raises(TreeError, match="empty"):
        load_tree(path)


def test_two_type_keys_in_one_node(tmp_path):
    path = write(
        tmp_path,
        """\
        root:
          sequence:
            children:
              - check: {atoms: "(on cup table)"}
                search: {object: cup}
        """,
    )
    error = fails_at(path, "- check:", "a node has exactly one type key, found check, search")
    assert "sequence" in error.fix


def test_duplicate_key(tmp_path):
    path = write(tmp_path, "root:\n  check: {atoms: '(on cup table)', atoms: '(on cup shelf)'}\n")
    fails_at(path, "check:", "key 'atoms' given twice")


def test_plans_are_numbered_with_their_tree_in_the_order_they_run():
    from vexm_bt.bt.plan_node import PlanNode

    def ids(loaded):
        return [n.plan_id for n in loaded.root.iterate() if isinstance(n, PlanNode)]

    first = load_tree(ROOT / "trees" / "bring_object.yaml")
    again = load_tree(ROOT / "trees" / "bring_object.yaml")  # a second tree in the same process starts from 0 too
    assert ids(first) == ids(again) == list(range(len(ids(first)))) and len(ids(first)) >= 4
