"""The robot language: which predicates are sensed, which actions are supply or egocentric.

A domain directory may hold a ``language.yaml`` beside its ``domain.pddl``. Without one (the
IPC suite), every predicate is sensed and every action is a supply action, with the primal
object guessed as the argument the effects mention most.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import yaml

from vexm_bt import textfiles, yamlfiles
from vexm_bt.atoms import Literal, parse_literal
from vexm_bt.errors import VexmError
from vexm_bt.planning.steps import ActionKind


@dataclasses.dataclass(frozen=True)
class ActionInfo:
    kind: ActionKind
    primal: str | None = None  # parameter name, e.g. "?x"
    fault: tuple[Literal, ...] = ()  # literals over parameters, applied by a flip fault


@dataclasses.dataclass
class Language:
    """What the language file says; defaults stand in for whatever it leaves out."""

    source: str | None = None
    internal: frozenset[str] = frozenset()
    actions: dict[str, ActionInfo] = dataclasses.field(default_factory=dict)
    objects: dict[str, dict[str, tuple[str, ...]]] = dataclasses.field(default_factory=dict)  # type -> name -> phrases
    openable: tuple[str, ...] = ()  # landmarks that open and close

    @property
    def declared(self) -> bool:
        """True when a language file was found (the lab), False for a bare PDDL domain."""
        return self.source is not None

    def is_sensed(self, predicate: str) -> bool:
        return predicate not in self.internal

    def action(self, name: str) -> ActionInfo:
        return self.actions.get(name, ActionInfo(ActionKind.SUPPLY))


KEYS = ("predicates", "actions", "objects", "openable")


def language_path_for(domain_path: Path) -> Path:
    return Path(domain_path).with_name("language.yaml")


def load_language(domain_path: Path, predicates: set[str], actions: dict[str, list[str]],
                  types: set[str] | None = None) -> Language:
    """Read the language file beside ``domain_path``; validate it against the domain (its object types too,
    where ``types`` gives them)."""
    path = language_path_for(domain_path)
    if not path.exists():
        return Language()
    data = _read(path)
    internal = set()
    for name, role in _mapping(data.get("predicates"), "'predicates'", path).items():
        name = str(name).lower()
        if name not in predicates:
            raise VexmError(f"predicate {name!r} is not in the domain", source=str(path), fix=f"use one of {sorted(predicates)}")
        if role not in ("sensed", "internal"):
            raise VexmError(f"predicate {name!r} has role {role!r}", source=str(path), fix="write 'sensed' or 'internal'")
        if role == "internal":
            internal.add(name)
    infos: dict[str, ActionInfo] = {}
    for name, spec in _mapping(data.get("actions"), "'actions'", path).items():
        name = str(name).lower()
        if name not in actions:
            raise VexmError(f"action {name!r} is not in the domain", source=str(path), fix=f"use one of {sorted(actions)}")
        spec = _mapping(spec, f"action {name!r}", path)
        try:
            kind = ActionKind(spec.get("kind", "supply"))
        except ValueError:
            raise VexmError(
                f"action {name!r} has kind {spec.get('kind')!r}", source=str(path), fix="write 'supply' or 'egocentric'"
            ) from None
        primal = spec.get("primal")
        if primal is not None and primal not in actions[name]:
            raise VexmError(
                f"action {name!r}: primal {primal!r} is not a parameter", source=str(path), fix=f"use one of {actions[name]}"
            )
        faults = spec.get("fault") or []
        if not isinstance(faults, list):
            raise VexmError(f"action {name!r}: fault must be a list of literals", source=str(path),
                            fix='write fault: ["(not (holding ?r ?x))", ...]')
        fault = tuple(_fault_literal(text, name, predicates, actions[name], path) for text in faults)
        infos[name] = ActionInfo(kind, primal, fault)
    objects, openable = _objects(data, path, types)
    return Language(str(path), frozenset(internal), infos, objects, openable)


def _read(path: Path) -> dict:
    """The language file as a mapping with only known keys; one line naming the file otherwise."""
    try:
        data = yamlfiles.load(textfiles.read_text(path, "language file"), str(path)) or {}
    except yaml.YAMLError as exc:
        problem, line = yamlfiles.describe_error(exc)
        raise VexmError(f"invalid YAML: {problem}", source=str(path), line=line, fix="check indentation and quoting") from None
    if not isinstance(data, dict):
        raise VexmError("expected a mapping with keys 'predicates' and 'actions'", source=str(path))
    unknown_keys = set(data) - set(KEYS)
    if unknown_keys:
        raise VexmError(f"unknown key {sorted(unknown_keys)[0]!r}", source=str(path), fix=f"use {', '.join(map(repr, KEYS))}")
    return data


def read_objects(path: Path, types: set[str] | None = None) -> tuple[dict[str, dict[str, tuple[str, ...]]], tuple[str, ...]]:
    """The ``objects`` (type -> name -> phrases) and ``openable`` sections of a language file, without the domain
    (what the lab's vocabulary needs at import time; ``load_language`` reads them with the domain's types)."""
    return _objects(_read(Path(path)), Path(path), types)


def _objects(data: dict, path: Path, types: set[str] | None):
    objects: dict[str, dict[str, tuple[str, ...]]] = {}
    seen: dict[str, str] = {}
    for kind, names in _mapping(data.get("objects"), "'objects'", path).items():
        kind = str(kind).lower()
        if types is not None and kind not in types:
            raise VexmError(f"objects: {kind!r} is not a type of the domain", source=str(path), fix=f"use one of {sorted(types)}")
        objects[kind] = {}
        for name, phrases in _mapping(names, f"objects of type {kind!r}", path).items():
            name = str(name).lower()
            if name in seen:
                raise VexmError(f"object {name!r} is listed under {seen[name]!r} and {kind!r}", source=str(path), fix="keep one")
            if not isinstance(phrases, str) or not phrases.strip():
                raise VexmError(f"object {name!r}: its phrases must be a text", source=str(path), fix=f"write {name}: {name}, another name")
            seen[name] = kind
            objects[kind][name] = tuple(" ".join(ph.lower().split()) for ph in phrases.split(",") if ph.strip())
    openable = data.get("openable") or []
    if not isinstance(openable, list) or any(str(n).lower() not in seen for n in openable):
        raise VexmError("openable must list objects named under 'objects'", source=str(path), fix="write openable: [toolbox, door]")
    return objects, tuple(str(n).lower() for n in openable)


def _mapping(value, what: str, path: Path) -> dict:
    """A mapping of the file (absent: empty); anything else is an error, not an AttributeError later."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise VexmError(f"{what} must be a mapping, got {type(value).__name__}", source=str(path), fix="write name: value pairs under it")
    return value


def _fault_literal(text: str, action: str, predicates: set[str], params: list[str], path: Path) -> Literal:
    """A flip-fault literal, checked against the domain so a typo fails at load time, not mid-run."""
    try:
        literal = parse_literal(str(text))
    except VexmError as exc:
        raise VexmError(f"action {action!r}: {exc.message}", source=str(path), fix=exc.fix) from None
    if literal.atom.predicate not in predicates:
        raise VexmError(f"action {action!r}: fault literal {text!r} uses unknown predicate {literal.atom.predicate!r}",
                        source=str(path), fix=f"use one of {sorted(predicates)}")
    unknown = [a for a in literal.atom.args if a.startswith("?") and a not in params]
    if unknown:
        raise VexmError(f"action {action!r}: fault literal {text!r} names {unknown[0]!r}, not a parameter",
                        source=str(path), fix=f"use one of {params} or a constant")
    return literal
