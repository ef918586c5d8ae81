"""Compose or load a user's YAML within bounds: nodes (aliases expanded), nesting depth, no cycles.

pyyaml's composer recurses once per nesting level (a RecursionError past ~300) and builds aliases
as shared nodes, so a "billion laughs" file composes in a moment and then explodes in whoever walks
it. This composer is a loop with an explicit stack that counts, as it goes, every node the way a
walker would meet it: an alias counts as the whole node it names. It stops at the first node past
a bound, so the time spent on a file is bounded by the bound, not by the file. Syntax errors are
pyyaml's own (``yaml.MarkedYAMLError``), so callers keep their messages; a bound, or a character
YAML refuses (pyyaml's ReaderError has no line), is a VexmError.
"""

from __future__ import annotations

import yaml
from yaml import events
from yaml.composer import ComposerError
from yaml.constructor import SafeConstructor
from yaml.nodes import MappingNode, ScalarNode, SequenceNode
from yaml.reader import ReaderError
from yaml.resolver import Resolver

from vexm_bt import input_limits
from vexm_bt.errors import VexmError

try:  # libyaml's parser: the pure-Python scanner takes tens of seconds a megabyte on a slow core
    from yaml.cyaml import CParser

    _EVENT_BASES: tuple = (CParser,)

    def _init_events(loader, text: str) -> None:
        CParser.__init__(loader, text)

except ImportError:  # pragma: no cover - pyyaml built without libyaml
    from yaml.parser import Parser
    from yaml.reader import Reader
    from yaml.scanner import Scanner

    _EVENT_BASES = (Reader, Scanner, Parser)

    def _init_events(loader, text: str) -> None:
        Reader.__init__(loader, text)
        Scanner.__init__(loader)
        Parser.__init__(loader)

_NO_KEY = object()


class NodeBudget:
    """How many YAML nodes one input may expand to, shared by a tree and everything it includes."""

    def __init__(self):
        self.limit = input_limits.YAML_NODES.value()
        self.used = 0

    def spend(self, count: int, source: str, mark) -> None:
        self.used += count
        if self.used > self.limit:
            raise VexmError(
                f"the YAML expands to more than {self.limit} nodes (every alias and include counted in full)",
                source=source, line=_line(mark),
                fix=f"remove repeated aliases or split the tree, or {input_limits.YAML_NODES.fix(self.limit)}",
            )


class _BoundedComposer:
    """pyyaml's Composer (get_single_node and friends) as a loop that enforces the bounds."""

    def _setup(self, source: str, budget: NodeBudget | None):
        self.anchors = {}
        self.source = source
        self.budget = budget or NodeBudget()
        self.behaviour_depth = input_limits.DEPTH.value()
        self.max_depth = self.behaviour_depth * input_limits.YAML_LEVELS_PER_BEHAVIOUR
        self.shapes: dict[int, tuple[int, int]] = {}  # id(node) -> (nodes, height) once the node is complete

    def get_single_node(self):
        self.get_event()  # STREAM-START
        document = self.compose_document() if not self.check_event(events.StreamEndEvent) else None
        if not self.check_event(events.StreamEndEvent):
            event = self.get_event()
            raise ComposerError("expected a single document in the stream", document.start_mark,
                                "but found another document", event.start_mark)
        self.get_event()  # STREAM-END
        return document

    def compose_document(self):
        self.get_event()  # DOCUMENT-START
        node = self._compose_root()
        self.get_event()  # DOCUMENT-END
        self.anchors = {}
        return node

    def _compose_root(self):
        stack: list[list] = []  # open collections: [node, nodes before it, height so far, pending key]
        while True:
            event = self.get_event()
            if isinstance(event, (events.SequenceEndEvent, events.MappingEndEvent)):
                node, before, height, _ = stack.pop()
                node.end_mark = event.end_mark
                self.shapes[id(node)] = (self.budget.used - before, height)
                child_height = height
            elif isinstance(event, events.AliasEvent):
                node = self._alias(event)
                size, child_height = self.shapes[id(node)]
                self._check_depth(len(stack) + child_height, event.start_mark)
                self.budget.spend(size, self.source, event.start_mark)
            else:
                if event.anchor is not None and event.anchor in self.anchors:
                    raise ComposerError(f"found duplicate anchor {event.anchor!r}; first occurrence",
                                        self.anchors[event.anchor].start_mark, "second occurrence", event.start_mark)
                self._check_depth(len(stack) + 1, event.start_mark)
                before = self.budget.used
                self.budget.spend(1, self.source, event.start_mark)
                node = self._new_node(event)
                if event.anchor is not None:
                    self.anchors[event.anchor] = node
                if not isinstance(node, ScalarNode):
                    stack.append([node, before, 1, _NO_KEY])
                    continue
                self.shapes[id(node)] = (1, 1)
                child_height = 1
            if not stack:
                return node
            parent = stack[-1]
            parent[2] = max(parent[2], child_height + 1)
            if isinstance(parent[0], SequenceNode):
                parent[0].value.append(node)
            elif parent[3] is _NO_KEY:
                parent[3] = node
            else:
                parent[0].value.append((parent[3], node))
                parent[3] = _NO_KEY

    def _new_node(self, event):
        implicit_tag = event.tag is None or event.tag == "!"
        if isinstance(event, events.ScalarEvent):
            tag = self.resolve(ScalarNode, event.value, event.implicit) if implicit_tag else event.tag
            return ScalarNode(tag, event.value, event.start_mark, event.end_mark, style=event.style)
        kind = SequenceNode if isinstance(event, events.SequenceStartEvent) else MappingNode
        tag = self.resolve(kind, None, event.implicit) if implicit_tag else event.tag
        return kind(tag, [], event.start_mark, None, flow_style=event.flow_style)

    def _alias(self, event):
        node = self.anchors.get(event.anchor)
        if node is None:
            raise ComposerError(None, None, f"found undefined alias {event.anchor!r}", event.start_mark)
        if id(node) not in self.shapes:  # still open: the alias sits inside the node it names
            raise VexmError(f"recursive alias *{event.anchor}: it refers to a node that contains it",
                            source=self.source, line=_line(event.start_mark),
                            fix="an alias may only repeat a node that is already complete")
        return node

    def _check_depth(self, depth: int, mark) -> None:
        if depth > self.max_depth:
            raise VexmError(
                f"the YAML is nested more than {self.max_depth} levels deep",
                source=self.source, line=_line(mark),
                fix=f"flatten it, or {input_limits.DEPTH.fix(self.behaviour_depth)}; "
                    f"{input_limits.DEPTH.env} counts behaviours, {input_limits.YAML_LEVELS_PER_BEHAVIOUR} YAML levels each",
            )


class _Loader(_BoundedComposer, *_EVENT_BASES, SafeConstructor, Resolver):
    def __init__(self, text: str, source: str, budget: NodeBudget | None):
        _init_events(self, text)
        SafeConstructor.__init__(self)
        Resolver.__init__(self)
        self._setup(source, budget)


def compose(text: str, source: str, budget: NodeBudget | None = None) -> yaml.Node | None:
    """The node graph of ``text`` (None when empty); ``budget`` shares the node bound across files."""
    return _run_loader(text, source, budget, "get_single_node")


def load(text: str, source: str):
    """``yaml.safe_load`` within the same bounds."""
    return _run_loader(text, source, None, "get_single_data")


def _run_loader(text: str, source: str, budget: NodeBudget | None, method: str):
    loader = _Loader(text, source, budget)
    try:
        return getattr(loader, method)()
    except ReaderError as exc:
        raise _character_error(exc, text, source) from None
    finally:
        loader.dispose()


def describe_error(exc: yaml.YAMLError) -> tuple[str, int | None]:
    """A pyyaml syntax error as one line of text (its problem, else its context, else its message) and the
    1-based line it points at (None without a mark): what each file reader puts in its own error line."""
    text = getattr(exc, "problem", None) or getattr(exc, "context", None) or str(exc) or "invalid YAML"
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    return " ".join(str(text).split()), _line(mark)


def _character_error(exc: ReaderError, text: str, source: str) -> VexmError:
    """A ReaderError has no mark, so callers could not say where: find the line here."""
    code = ord(exc.character) if isinstance(exc.character, str) else exc.character
    return VexmError(f"YAML does not allow the character U+{code:04X}", source=source,
                     line=text.count("\n", 0, exc.position) + 1, fix="delete it: a control character, or a corrupt file")


def _line(mark) -> int | None:
    return mark.line + 1 if mark is not None else None
