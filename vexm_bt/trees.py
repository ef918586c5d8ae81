"""YAML task trees: a documented schema, validated with line numbers, compiled at load time.

A tree file::

    name: bring-object                      # optional
    params:                                 # optional: --param K=V overrides the defaults
      object: {default: spraybottle, choices: [spraybottle, screwdriver, hammer, cup]}
    domain: ../domains/pddl/lab/domain.pddl           # relative to this file
    problem: ../domains/pddl/lab/problems/bring-{object}-table.pddl
    root:
      sequence:
        children:
          - plan: {task: "take the {object} and hand it to the person"}

Node types (each node is a mapping with exactly one of these keys):
``sequence`` / ``selector`` {children, name, memory}; ``parallel`` {children, name,
policy: all|one}; ``plan`` {goal: atom or list of atoms | task: sentence, name, planner};
``action`` {action, args, name}; ``check`` {atoms, name}; ``search`` {object, name};
``retry`` {attempts, child}; ``timeout`` {seconds, child}; ``include`` {file, params}.
``{param}`` in any string is replaced by the parameter's value.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Iterable
from pathlib import Path

import py_trees
import yaml

from vexm_bt import input_limits, textfiles, yamlfiles
from vexm_bt.atoms import Atom, Literal, parse_literal
from vexm_bt.errors import TreeError, VexmError
from vexm_bt.includes import IncludeRoots
from vexm_bt.planning.session import PlanningSession

NODE_TYPES = ("sequence", "selector", "parallel", "plan", "action", "check", "search", "retry", "timeout", "include")
_FIELDS = {
    "sequence": {"children": True, "name": False, "memory": False},
    "selector": {"children": True, "name": False, "memory": False},
    "parallel": {"children": True, "name": False, "policy": False},
    "plan": {"goal": False, "task": False, "name": False, "planner": False},
    "action": {"action": True, "args": False, "name": False},
    "check": {"atoms": True, "name": False},
    "search": {"object": True, "name": False},
    "retry": {"attempts": True, "child": True},
    "timeout": {"seconds": True, "child": True},
    "include": {"file": True, "params": False},
}
_TOP = {"name", "params", "domain", "problem", "root", "description"}
_PARAM = re.compile(r"\{([A-Za-z_][A-Za-z0-9_]*)\}")
_PARAM_FIELDS = ("default", "choices")
# A parameter's value inside a path: one file name, never a way up or out of the folder.
_PLAIN_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]*")


@dataclasses.dataclass
class LoadedTree:
    """A compiled tree with the session it was planned in; its plans numbered in the order they run."""

    name: str
    root: py_trees.behaviour.Behaviour
    session: PlanningSession
    params: dict[str, str]
    source: Path

    def __post_init__(self) -> None:
        from vexm_bt.bt.plan_node import number_plans

        number_plans(self.root)


def parse_params(pairs: list[str] | None) -> dict[str, str]:
    """``["object=hammer"]`` -> ``{"object": "hammer"}``; a malformed pair is a VexmError."""
    out: dict[str, str] = {}
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise VexmError(f"bad --param {pair!r}", fix="write --param KEY=VALUE, e.g. --param object=hammer")
        out[key.strip()] = value.strip()
    return out


def load_tree(
    path: str | Path, params: dict[str, str] | None = None, planner: str | None = None, timeout: float | None = None,
    initial_state=None, allow_include: Iterable[str | Path] = (),
) -> LoadedTree:
    """Read, validate and compile a tree file; every error names the file, the line and the fix.

    ``initial_state(session)``, when given, replaces the problem file's ``:init`` by what it returns
    (a robot perceives its initial state; the problem file then gives only the objects).
    ``allow_include``: folders beyond the tree's own and trees/ that includes may read from.
    """
    path = Path(path)
    roots = IncludeRoots(path, allow_include or ())
    budget = yamlfiles.NodeBudget()  # one budget for the tree and all it includes
    doc = _compose(path, budget)
    top = _mapping(doc, path, "the tree file")
    for key, (knode, _) in top.items():
        if key not in _TOP:
            raise TreeError(
                f"unknown top-level key {key!r}", source=str(path), line=_line(knode), fix=f"use {', '.join(sorted(_TOP))}"
            )
    values = _resolve_params(top, params or {}, path)
    for required in ("domain", "problem", "root"):
        if required not in top:
            raise TreeError(
                f"missing top-level key {required!r}",
                source=str(path),
                line=1,
                fix=f"add '{required}:' (see the tree schema in the README)",
            )
    domain = _path_value(top["domain"][1], values, path)
    problem = _path_value(top["problem"][1], values, path)
    for key, file in (("domain", domain), ("problem", problem)):
        if not file.is_file():
            raise TreeError(
                f"{key} file {file} not found",
                source=str(path),
                line=_line(top[key][1]),
                fix="check the path (relative to the tree file) and the parameters in it",
            )
    kwargs = {"planner": planner} if planner else {}
    if timeout:
        kwargs["timeout"] = timeout
    session = PlanningSession(domain, problem, **kwargs)
    if initial_state is not None:
        session.initial_state = frozenset(initial_state(session))
    builder = _Builder(session, planner, roots, budget)
    root = builder.build(top["root"][1], values, path)
    name = _scalar(top["name"][1], values, path) if "name" in top else path.stem
    return LoadedTree(name, root, session, values, path)


def tree_for_problem(
    domain: str | Path, problem: str | Path, planner: str | None = None, timeout: float | None = None, initial_state=None
) -> LoadedTree:
    """A tree for a bare PDDL pair: the problem's goal as one plan (``initial_state`` as in :func:`load_tree`)."""
    kwargs = {"planner": planner} if planner else {}
    if timeout:
        kwargs["timeout"] = timeout
    session = PlanningSession(domain, problem, **kwargs)
    if initial_state is not None:
        session.initial_state = frozenset(initial_state(session))
    from vexm_bt.bt.compiler import compile_goals

    root, _ = compile_goals(session, [session.goal], name=Path(problem).stem, planner=planner)
    return LoadedTree(Path(problem).stem, root, session, {}, Path(problem))


# ---------------------------------------------------------------- YAML nodes with lines


def _compose(path: Path, budget: yamlfiles.NodeBudget) -> yaml.Node:
    try:
        text = textfiles.read_text(path, "tree file", missing_fix="give the path of a YAML tree, e.g. trees/bring_object.yaml")
        node = yamlfiles.compose(text, str(path), budget)
    except VexmError as exc:  # unreadable, not UTF-8, or past a bound: the same one line, as a TreeError
        raise TreeError(exc.message, source=exc.source, line=exc.line, fix=exc.fix) from None
    except yaml.YAMLError as exc:
        problem, line = yamlfiles.describe_error(exc)
        raise TreeError(f"malformed YAML: {problem}", source=str(path), line=line, fix="check indentation, colons and quotes") from None
    if node is None:
        raise TreeError("the tree file is empty", source=str(path), fix="write a tree (see the README's tree schema)")
    return node


def _line(node: yaml.Node) -> int:
    return node.start_mark.line + 1


def _mapping(node: yaml.Node, path: Path, what: str) -> dict[str, tuple[yaml.Node, yaml.Node]]:
    if not isinstance(node, yaml.MappingNode):
        raise TreeError(f"{what} must be a mapping", source=str(path), line=_line(node), fix="write key: value pairs")
    out: dict[str, tuple[yaml.Node, yaml.Node]] = {}
    for knode, vnode in node.value:
        key = str(knode.value)
        if key in out:
            raise TreeError(f"key {key!r} given twice", source=str(path), line=_line(knode), fix="keep one")
        out[key] = (knode, vnode)
    return out


def _raw_scalar(node: yaml.Node, path: Path, what: str = "value") -> str:
    if not isinstance(node, yaml.ScalarNode):
        raise TreeError(f"{what} must be a single value", source=str(path), line=_line(node), fix="write a string or number")
    return str(node.value)


def _scalar(node: yaml.Node, values: dict[str, str], path: Path, what: str = "value", in_path: bool = False) -> str:
    text = _raw_scalar(node, path, what)

    def sub(match: re.Match) -> str:
        name = match.group(1)
        if name not in values:
            raise TreeError(
                f"unknown parameter {{{name}}}",
                source=str(path),
                line=_line(node),
                fix=f"declare it under 'params:' or use one of {sorted(values) or 'none'}",
            )
        if in_path and not _PLAIN_NAME.fullmatch(values[name]):
            raise TreeError(
                f"parameter {name}={values[name]!r} goes into a file path, so it must be a plain name",
                source=str(path),
                line=_line(node),
                fix=f"pass --param {name}=NAME with letters, digits, '-', '_' and '.' only (no '/', no leading '.')",
            )
        return values[name]

    return _PARAM.sub(sub, text)


def _path_value(node: yaml.Node, values: dict[str, str], path: Path) -> Path:
    value = Path(_scalar(node, values, path, "a path", in_path=True))
    return value if value.is_absolute() else (path.parent / value)


def param_choices(path: str | Path) -> dict[str, tuple[str, ...]]:
    """The parameters a tree file declares and the values each allows (empty where it lists no choices),
    read without planning: what experiments and datasets draw their objects and sources from."""
    path = Path(path)
    top = _mapping(_compose(path, yamlfiles.NodeBudget()), path, "the tree file")
    return {name: tuple(choices or ()) for name, (_, _, choices) in _param_specs(top, path).items()}


def _param_specs(top, path: Path) -> dict[str, tuple[yaml.Node, str | None, list[str] | None]]:
    """name -> (its key node, its default, its choices) of the ``params`` block, each field checked."""
    declared = _mapping(top["params"][1], path, "'params'") if "params" in top else {}
    specs = {}
    for name, (knode, vnode) in declared.items():
        spec = _mapping(vnode, path, f"parameter {name!r}") if isinstance(vnode, yaml.MappingNode) else None
        for key, (k, _) in (spec or {}).items():
            if key not in _PARAM_FIELDS:  # a misspelt 'default' would otherwise leave the parameter without one
                raise TreeError(
                    f"parameter {name!r} has no field {key!r}",
                    source=str(path),
                    line=_line(k),
                    fix=f"a parameter takes {' and '.join(_PARAM_FIELDS)}, e.g. {name}: {{default: x, choices: [x, y]}}",
                )
        default = (
            _raw_scalar(spec["default"][1], path)
            if spec and "default" in spec
            else (None if spec is not None else _raw_scalar(vnode, path))
        )
        choices = None
        if spec and "choices" in spec:
            cnode = spec["choices"][1]
            if not isinstance(cnode, yaml.SequenceNode):
                raise TreeError(f"choices of {name!r} must be a list", source=str(path), line=_line(cnode), fix="write [a, b]")
            choices = [_raw_scalar(c, path) for c in cnode.value]
        specs[name] = (knode, default, choices)
    return specs


def _resolve_params(top, given: dict[str, str], path: Path) -> dict[str, str]:
    values: dict[str, str] = {}
    for name, (knode, default, choices) in _param_specs(top, path).items():
        value = given.get(name, default)
        if value is None:
            raise TreeError(
                f"parameter {name!r} has no value",
                source=str(path),
                line=_line(knode),
                fix=f"pass --param {name}=VALUE or give it a default",
            )
        if choices is not None and value not in choices:
            raise TreeError(
                f"parameter {name}={value!r} is not one of {', '.join(choices)}",
                source=str(path),
                line=_line(knode),
                fix=f"pass --param {name}=<one of {', '.join(choices)}>",
            )
        values[name] = value
    unknown = sorted(set(given) - set(values))
    if unknown:
        raise TreeError(
            f"unknown parameter {unknown[0]!r}",
            source=str(path),
            line=_line(top["params"][0]) if "params" in top else 1,
            fix=f"this tree takes {', '.join(sorted(values)) or 'no parameters'}",
        )
    return values


# ---------------------------------------------------------------- building


class _Builder:
    """Turns validated YAML nodes into behaviours; plans are compiled in document order."""

    def __init__(self, session: PlanningSession, planner: str | None, roots: IncludeRoots, budget: yamlfiles.NodeBudget):
        self.session, self.planner = session, planner
        self.roots, self.budget = roots, budget
        self.state: frozenset[Atom] = session.initial_state
        self.including: list[str] = []  # resolved paths of the files being included, outermost first
        self.depth, self.max_depth = 0, input_limits.DEPTH.value()

    def build(self, node: yaml.Node, values: dict[str, str], path: Path) -> py_trees.behaviour.Behaviour:
        # Counted across includes; it also keeps this recursive builder well inside Python's stack.
        if self.depth >= self.max_depth:
            raise TreeError(
                f"behaviours are nested more than {self.max_depth} deep",
                source=str(path),
                line=_line(node),
                fix=f"put steps side by side in one sequence instead of nesting them, or {input_limits.DEPTH.fix(self.max_depth)}",
            )
        self.depth += 1
        try:
            return self._build(node, values, path)
        finally:
            self.depth -= 1

    def _build(self, node: yaml.Node, values: dict[str, str], path: Path) -> py_trees.behaviour.Behaviour:
        fields = _mapping(node, path, "a tree node")
        if len(fields) != 1:
            raise TreeError(
                f"a node has exactly one type key, found {', '.join(fields) or 'none'}",
                source=str(path),
                line=_line(node),
                fix=f"use one of {', '.join(NODE_TYPES)}",
            )
        ((kind, (knode, body)),) = fields.items()
        if kind not in NODE_TYPES:
            raise TreeError(
                f"unknown node type {kind!r}", source=str(path), line=_line(knode), fix=f"use one of {', '.join(NODE_TYPES)}"
            )
        if kind == "plan" and isinstance(body, yaml.ScalarNode):
            spec = {"task": (knode, body)}  # shorthand: plan: "take the cup to the person"
        else:
            spec = _mapping(body, path, f"the {kind} node")
        allowed = _FIELDS[kind]
        for key, (k, _) in spec.items():
            if key not in allowed:
                raise TreeError(
                    f"{kind} has no field {key!r}", source=str(path), line=_line(k), fix=f"{kind} takes {', '.join(allowed)}"
                )
        for key, required in allowed.items():
            if required and key not in spec:
                raise TreeError(
                    f"{kind} needs a {key!r} field", source=str(path), line=_line(knode), fix=f"add '{key}:' to the {kind} node"
                )
        try:
            return getattr(self, f"_{kind}")(spec, values, path, knode)
        except VexmError as exc:
            if exc.source:
                raise
            raise TreeError(exc.message, source=str(path), line=_line(knode), fix=exc.fix) from None

    def _name(self, spec, values, path, default: str) -> str:
        return _scalar(spec["name"][1], values, path) if "name" in spec else default

    def _children(self, spec, values, path) -> list[py_trees.behaviour.Behaviour]:
        cnode = spec["children"][1]
        if not isinstance(cnode, yaml.SequenceNode) or not cnode.value:
            raise TreeError(
                "children must be a non-empty list", source=str(path), line=_line(cnode), fix="list the child nodes with '- '"
            )
        return [self.build(c, values, path) for c in cnode.value]

    def _bool(self, spec, key, values, path, default: bool) -> bool:
        if key not in spec:
            return default
        text = _scalar(spec[key][1], values, path).lower()
        if text not in ("true", "false"):
            raise TreeError(f"{key} must be true or false", source=str(path), line=_line(spec[key][1]), fix="write true or false")
        return text == "true"

    def _number(self, spec, key, values, path, cast):
        text = _scalar(spec[key][1], values, path)
        try:
            value = cast(text)
        except ValueError:
            value = None
        if value is None or not math.isfinite(value) or value <= 0:  # float() takes 'nan' and 'inf'
            raise TreeError(
                f"{key} must be a positive {'finite ' if cast is float else ''}{cast.__name__}, got {text!r}",
                source=str(path),
                line=_line(spec[key][1]),
                fix=f"write e.g. {key}: 3",
            )
        return value

    def _sequence(self, spec, values, path, knode):
        return py_trees.composites.Sequence(
            self._name(spec, values, path, "sequence"),
            memory=self._bool(spec, "memory", values, path, True),
            children=self._children(spec, values, path),
        )

    def _selector(self, spec, values, path, knode):
        return py_trees.composites.Selector(
            self._name(spec, values, path, "selector"),
            memory=self._bool(spec, "memory", values, path, True),
            children=self._children(spec, values, path),
        )

    def _parallel(self, spec, values, path, knode):
        policy = _scalar(spec["policy"][1], values, path) if "policy" in spec else "all"
        policies = {"all": py_trees.common.ParallelPolicy.SuccessOnAll, "one": py_trees.common.ParallelPolicy.SuccessOnOne}
        if policy not in policies:
            raise TreeError(f"parallel policy {policy!r}", source=str(path), line=_line(spec["policy"][1]), fix="use all or one")
        return py_trees.composites.Parallel(
            self._name(spec, values, path, "parallel"), policy=policies[policy](), children=self._children(spec, values, path)
        )

    def _atoms(self, node, values, path) -> list[Literal]:
        items = node.value if isinstance(node, yaml.SequenceNode) else [node]
        out = []
        for item in items:
            try:
                literal = parse_literal(_scalar(item, values, path, "an atom"))
                self.session.check_literal(literal)
            except VexmError as exc:
                raise TreeError(exc.message, source=str(path), line=_line(item), fix=exc.fix) from None
            out.append(literal)
        return out

    def _plan(self, spec, values, path, knode):
        from vexm_bt.bt.compiler import compile_goals

        if ("goal" in spec) == ("task" in spec):
            raise TreeError(
                "a plan node needs exactly one of 'goal' or 'task'",
                source=str(path),
                line=_line(knode),
                fix='write goal: (holding robot cup)  or  task: "bring the cup to the person"',
            )
        if "goal" in spec:
            goals = [self._atoms(spec["goal"][1], values, path)]
            label = "plan"
        else:
            from vexm_bt.tasks import parse_task

            node = spec["task"][1]
            sentence = _scalar(node, values, path, "a task sentence")
            try:
                task = parse_task(sentence)
            except VexmError as exc:
                raise TreeError(exc.message, source=str(path), line=_line(node), fix=exc.fix) from None
            goals = [[parse_literal(g)] for g in task.goals]
            for goal in goals:
                self.session.check_literal(goal[0], source=str(path), line=_line(node))
            label = f"task: {sentence}"
        planner = _scalar(spec["planner"][1], values, path) if "planner" in spec else self.planner
        root, self.state = compile_goals(self.session, goals, self.state, self._name(spec, values, path, label), planner)
        return root

    def _action(self, spec, values, path, knode):
        from vexm_bt.bt.plan_node import PlanNode

        name = _scalar(spec["action"][1], values, path, "an action name")
        args_node = spec["args"][1] if "args" in spec else None
        if args_node is not None and not isinstance(args_node, yaml.SequenceNode):
            raise TreeError("args must be a list", source=str(path), line=_line(args_node), fix="write args: [robot, table]")
        args = [_scalar(a, values, path) for a in args_node.value] if args_node is not None else []
        step = self.session.step(name, args)
        plan = self.session._parsed(step.post, [step], self.state, "given", 0.0)
        self.state = plan.states[-1]
        return PlanNode(plan, label=self._name(spec, values, path, f"action {step.name}"))

    def _check(self, spec, values, path, knode):
        from vexm_bt.bt.idioms import standalone_check

        literals = self._atoms(spec["atoms"][1], values, path)
        return standalone_check(self._name(spec, values, path, "check " + " ".join(map(str, literals))), tuple(literals))

    def _search(self, spec, values, path, knode):
        from vexm_bt.bt.idioms import standalone_search

        target = _scalar(spec["object"][1], values, path)
        if target not in self.session.objects:
            raise TreeError(
                f"unknown object {target!r}",
                source=str(path),
                line=_line(spec["object"][1]),
                fix=f"use one of {', '.join(sorted(self.session.objects))}",
            )
        return standalone_search(self._name(spec, values, path, f"search {target}"), target)

    def _retry(self, spec, values, path, knode):
        attempts = self._number(spec, "attempts", values, path, int)
        child = self.build(spec["child"][1], values, path)
        return py_trees.decorators.Retry(f"retry x{attempts}", child=child, num_failures=attempts)

    def _timeout(self, spec, values, path, knode):
        seconds = self._number(spec, "seconds", values, path, float)
        child = self.build(spec["child"][1], values, path)
        return py_trees.decorators.Timeout(f"timeout {seconds:g}s", child=child, duration=seconds)

    def _include(self, spec, values, path, knode):
        file = _path_value(spec["file"][1], values, path)
        real = self.roots.check(file, str(path), _line(spec["file"][1]))
        if real in self.including:
            raise TreeError(
                f"include cycle through {file}", source=str(path), line=_line(knode), fix="remove the circular include"
            )
        given = dict(values)
        explicit = _mapping(spec["params"][1], path, "include params") if "params" in spec else {}
        for key, (_, v) in explicit.items():
            given[key] = _scalar(v, values, path)
        doc = _compose(file, self.budget)
        top = _mapping(doc, file, "the included tree file")
        if "root" not in top:
            raise TreeError("included file has no 'root'", source=str(file), line=1, fix="add 'root:'")
        declared = set(_mapping(top["params"][1], file, "'params'")) if "params" in top else set()
        for key, (k, _) in explicit.items():
            if key not in declared:  # a parameter passed on purpose that nothing reads is a typo
                raise TreeError(
                    f"{file.name} has no parameter {key!r}",
                    source=str(path),
                    line=_line(k),
                    fix=f"it takes {', '.join(sorted(declared)) or 'no parameters'}",
                )
        inner = _resolve_params(top, {k: v for k, v in given.items() if k in declared}, file)
        self.including.append(real)
        try:
            return self.build(top["root"][1], inner, file)
        finally:
            self.including.pop()
