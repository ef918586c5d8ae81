"""Task sentence -> ordered PDDL goals: a naive Bayes task class plus grounding by synonyms."""

from __future__ import annotations

import functools
import importlib.resources
import re
from dataclasses import dataclass

from sklearn.feature_extraction.text import CountVectorizer
from sklearn.naive_bayes import MultinomialNB
from sklearn.pipeline import Pipeline

from vexm_bt.errors import TaskError
from vexm_bt.planning.vocabulary import lab

CLASSES = ("bring", "putaway")

# A verb both classes use ("move it", "lift it", "keep it", "clear it") scores
# 0.55-0.64 on its own; corpus sentences classified with themselves left out of
# training score >= 0.77 whenever they are classified right. 0.7 sits in the gap:
# a sentence with no more evidence than a shared verb is refused, not guessed.
MIN_PROBABILITY = 0.7

# Canonical lab names (the PDDL objects) by kind, with the phrases that name them: the lab's vocabulary.
KINDS = lab().phrases
KIND_OF = {name: kind for kind, names in KINDS.items() for name in names}
PHRASES = {
    tuple(phrase.split()): name for names in KINDS.values() for name, phrases in names.items() for phrase in phrases
}
ITEMS = sorted(KINDS["item"])

# Words that ask for an action; the classifier's other words (articles, pronouns,
# politeness) are in its vocabulary too but are no evidence that a task was asked.
_VERBS = """bring take fetch get grab hand give pass carry deliver retrieve pick have need want
like use lay put away store tidy pack stow drop return place stash keep clear clean lock move
go belong lift open"""
TASK_WORDS = frozenset(_VERBS.split())

# A place's role comes from the nearest preposition at most LOOKBACK words before it
# ("from the top of the shelf").
SOURCE_PREPS = frozenset({"from", "off", "of", "out"})
MOTION_PREPS = frozenset({"to", "into", "onto", "toward", "towards", "for"})
INSIDE_PREPS = frozenset({"in", "inside"})
PREPS = SOURCE_PREPS | MOTION_PREPS | INSIDE_PREPS | {"on", "at", "upon"}
LOOKBACK = 3

_KNOWN = {w for p in PHRASES for w in p} | TASK_WORDS
_LONGEST = max(len(p) for p in PHRASES)


@dataclass(frozen=True)
class TaskGoals:
    """A grounded task: its class, the lab names it is about and its goals in execution order."""

    task_class: str
    object: str
    source: str | None
    recipient: str | None
    destination: str | None
    goals: tuple[str, ...]

    def to_json(self) -> dict:
        """The task as a JSON-ready dict."""
        return {
            "class": self.task_class,
            "object": self.object,
            "source": self.source,
            "recipient": self.recipient,
            "destination": self.destination,
            "goals": list(self.goals),
        }


@dataclass(frozen=True)
class _Mention:
    """One grounded phrase: its lab name, token span and the preposition before it."""

    name: str
    start: int
    end: int
    prep: str | None

    @property
    def kind(self) -> str:
        return KIND_OF[self.name]


def _lemma(word: str) -> str:
    """The singular of a word when that is a known word ("shelves" -> "shelf"), else the word."""
    if word in _KNOWN:
        return word
    for suffix, repl in (("ves", "f"), ("ies", "y"), ("es", ""), ("s", "")):
        if word.endswith(suffix) and word[: -len(suffix)] + repl in _KNOWN:
            return word[: -len(suffix)] + repl
    return word


def tokens(sentence: str) -> list[str]:
    """Lowercase word tokens without punctuation, plurals of known words made singular."""
    return [_lemma(w) for w in re.findall(r"[a-z0-9]+", sentence.lower())]


def _mentions(words: list[str]) -> list[_Mention]:
    """The lab names in a token list, longest phrase first, left to right."""
    found: list[_Mention] = []
    i = 0
    while i < len(words):
        for n in range(min(_LONGEST, len(words) - i), 0, -1):
            name = PHRASES.get(tuple(words[i : i + n]))
            if name:
                # A preposition belongs to this name only if no other name stands between.
                floor = max(found[-1].end if found else 0, i - LOOKBACK)
                preps = [w for w in words[floor:i] if w in PREPS]
                found.append(_Mention(name, i, i + n, preps[-1] if preps else None))
                i += n
                break
        else:
            i += 1
    return found


def features(sentence: str) -> list[str]:
    """Classifier tokens: names replaced by their kind so that the class generalises over objects."""
    words = tokens(sentence)
    for m in reversed(_mentions(words)):
        words[m.start : m.end] = [f"<{m.name}>" if m.kind == "agent" else f"<{m.kind}>"]
    return words


def parse_corpus(text: str, source: str = "<corpus>") -> list[tuple[str, str]]:
    """The (class, sentence) pairs of corpus text: class<TAB>sentence lines, # comments."""
    pairs = []
    for number, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        cls, sep, sentence = line.partition("\t")
        if not sep or cls not in CLASSES or not sentence.strip():
            raise TaskError(
                f"bad corpus line {line!r}",
                source=source,
                line=number,
                fix=f"write class<TAB>sentence with class one of {', '.join(CLASSES)}",
            )
        pairs.append((cls, sentence.strip()))
    return pairs


def load_corpus() -> list[tuple[str, str]]:
    """The (class, sentence) pairs of the corpus shipped as package data."""
    path = importlib.resources.files("vexm_bt") / "data" / "task_corpus.tsv"
    return parse_corpus(path.read_text(encoding="utf-8"), str(path))


def make_pipeline() -> Pipeline:
    """An untrained bag-of-words multinomial naive Bayes classifier."""
    # Unigrams: with bigrams too, leave-one-out accuracy fell (0.98 from 0.996) and p got more overconfident.
    vectorizer = CountVectorizer(tokenizer=features, lowercase=False, token_pattern=None)
    return Pipeline([("bow", vectorizer), ("nb", MultinomialNB())])


@functools.lru_cache(maxsize=1)
def classifier() -> Pipeline:
    """The classifier trained on the shipped corpus (milliseconds, so trained at first use)."""
    labels, sentences = zip(*load_corpus())
    return make_pipeline().fit(list(sentences), list(labels))


def classify(sentence: str) -> tuple[str, float, list[str]]:
    """The likeliest class, its probability and the sentence's task words the classifier knows."""
    model = classifier()
    probs = model.predict_proba([sentence])[0]
    best = int(probs.argmax())
    known = model.named_steps["bow"].vocabulary_
    evidence = [w for w in features(sentence) if w in TASK_WORDS and w in known]
    return str(model.classes_[best]), float(probs[best]), evidence


def _role(m: _Mention, task_class: str) -> str:
    """Whether a place is where the object comes from or where it goes."""
    if m.prep in SOURCE_PREPS:
        return "source"
    if m.prep in MOTION_PREPS:
        return "destination"
    # "in the box" is where a put-away ends but where a brought object lies.
    if task_class == "putaway" and (m.kind == "container" or m.prep in INSIDE_PREPS):
        return "destination"
    return "source"


def goals_for(task_class: str, obj: str) -> tuple[str, ...]:
    """The goal atoms of a task, in execution order."""
    if task_class == "bring":
        return (
            f"(holding robot {obj})",
            "(closeto robothand hand)",
            f"(holding person {obj})",
            "(free robot robothand)",
        )
    # The lid is opened first, while the hand is still free.
    return (
        "(clear toolbox)",
        f"(holding robot {obj})",
        f"(inside {obj} toolbox)",
        "(free robot robothand)",
    )


def parse_task(sentence: str) -> TaskGoals:
    """Map a task sentence to its class, grounded names and ordered goals, or raise TaskError."""
    shown = " ".join(sentence.split())
    shown = shown if len(shown) <= 80 else shown[:77] + "..."

    def fail(understood: str, fix: str) -> TaskError:
        return TaskError(f'could not map "{shown}" to a task: {understood}', fix=fix)

    if not shown:
        raise fail("the sentence is empty", "say e.g. 'bring me the cup from the table'")
    task_class, p, evidence = classify(sentence)
    if not evidence:
        # No class is reported: without a task word its probability comes from words like "me"
        # and "the" alone ("make me a coffee" scores p=1.00 for bring), which is no understanding.
        raise fail(
            "not understood, no task word in it",
            "ask with a verb such as bring, fetch, hand, put away, store, e.g. 'bring me the cup from the table'",
        )
    guess = f"understood class '{task_class}' (p={p:.2f})"
    if p < MIN_PROBABILITY:
        raise fail(
            f"{guess}, below the {MIN_PROBABILITY} needed to tell bring from putaway",
            "say either bring/hand ... to the person or put ... away in the toolbox",
        )

    mentions = _mentions(tokens(sentence))
    items = list(dict.fromkeys(m.name for m in mentions if m.kind == "item"))
    if not items:
        direct = [m for m in mentions if m.kind != "item" and m.name != "person" and m.prep is None]
        if direct:
            raise fail(
                f"{guess} of '{direct[0].name}', but a {direct[0].kind} cannot be grasped",
                f"name one of: {', '.join(ITEMS)}",
            )
        raise fail(f"{guess} but no object", f"name one of: {', '.join(ITEMS)}")
    if len(items) > 1:
        raise fail(
            f"{guess} but two objects, {' and '.join(repr(i) for i in items)}",
            "name one object per sentence",
        )
    obj = items[0]
    understood = f"{guess} of '{obj}'"

    # People are the recipient whatever their preposition; only places have roles.
    roles = [(m.name, _role(m, task_class)) for m in mentions if m.kind not in ("item", "agent")]
    sources = list(dict.fromkeys(name for name, role in roles if role == "source"))
    targets = list(dict.fromkeys(name for name, role in roles if role == "destination"))
    if len(sources) > 1:
        raise fail(
            f"{understood} but two sources, {' and '.join(repr(s) for s in sources)}",
            "name one place",
        )
    if sources and KIND_OF[sources[0]] == "fixture":
        raise fail(
            f"{understood} from '{sources[0]}', but nothing lies on a fixture",
            "say from the table or the shelf",
        )
    source = sources[0] if sources else None
    if task_class == "bring":
        if targets:
            raise fail(
                f"{understood} to '{targets[0]}', but bring hands the object to the person",
                "say put ... away in the toolbox to store it",
            )
        return TaskGoals("bring", obj, source, "person", None, goals_for("bring", obj))
    wrong = [t for t in targets if KIND_OF[t] != "container"]
    if wrong:
        raise fail(
            f"{understood} into '{wrong[0]}', but a {KIND_OF[wrong[0]]} is not a container",
            "put things away in the toolbox",
        )
    if source == "toolbox":
        raise fail(
            f"{understood} from the toolbox into the toolbox",
            "say where the object lies now",
        )
    return TaskGoals("putaway", obj, source, None, "toolbox", goals_for("putaway", obj))
