"""Tests for vexm_bt.tasks: task sentences to ordered goals."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.model_selection import LeaveOneOut, cross_val_predict

from vexm_bt import tasks
from vexm_bt.errors import TaskError, VexmError

# Sentences of our own, none in the corpus: (sentence, class, object, source).
PARAPHRASES = [
    (
        "would you be so kind as to bring me the mug from the desk",
        "bring",
        "cup",
        "table",
    ),
    (
        "fetch the hammer off the top shelf and hand it to the visitor",
        "bring",
        "hammer",
        "shelf",
    ),
    (
        "the guest would like her water bottle from the table",
        "bring",
        "bottle",
        "table",
    ),
    ("grab the screw-driver from the shelves for him", "bring", "screwdriver", "shelf"),
    ("please pass the operator a wrench", "bring", "spanner", None),
    (
        "Robot: give the spanner on the bookcase to the user!",
        "bring",
        "spanner",
        "shelf",
    ),
    (
        "could you carry the spray bottle over to the woman, it's on the work table",
        "bring",
        "spraybottle",
        "table",
    ),
    ("I need my coffee cup, it is on the desk", "bring", "cup", "table"),
    ("get her the bottle on the shelf", "bring", "bottle", "shelf"),
    ("hand the man the hammer", "bring", "hammer", None),
    ("bring both of us the screwdriver", "bring", "screwdriver", None),
    (
        "Spray bottle from the bookshelf: bring it to the visitor.",
        "bring",
        "spraybottle",
        "shelf",
    ),
    (
        "please hand the screwdriver on the desk to the customer",
        "bring",
        "screwdriver",
        "table",
    ),
    ("get me the spanner out of the toolbox", "bring", "spanner", "toolbox"),
    ("Put the hammer from the desk away in the toolbox.", "putaway", "hammer", "table"),
    ("tidy the mugs away into the tool box", "putaway", "cup", None),
    ("STORE THE WRENCH IN THE TOOLBOX", "putaway", "spanner", None),
    (
        "please stow the spray bottle that is on the shelf in the box",
        "putaway",
        "spraybottle",
        "shelf",
    ),
    (
        "could the screwdriver go back into the toolbox from the table",
        "putaway",
        "screwdriver",
        "table",
    ),
    (
        "pack the bottle from the bookshelf into the toolbox",
        "putaway",
        "bottle",
        "shelf",
    ),
    (
        "drop the screw driver in the toolbox when you are done",
        "putaway",
        "screwdriver",
        None,
    ),
    ("tidy up the hammer off the shelves", "putaway", "hammer", "shelf"),
    ("return the cup from the table to the toolbox", "putaway", "cup", "table"),
    ("place the sprayer in the tool box", "putaway", "spraybottle", None),
    ("the bottle on the desk should be put away", "putaway", "bottle", "table"),
    ("put away that spanner, thanks", "putaway", "spanner", None),
    ("stow the mug that sits on the shelf away", "putaway", "cup", "shelf"),
    ("the hammer can go in the tool box now", "putaway", "hammer", None),
]

# (sentence, a fragment the one-line message must contain)
ERRORS = [
    ("", "empty"),
    ("   \n ", "empty"),
    ("make me a sandwich", "no task word"),
    ("colourless green ideas sleep furiously", "no task word"),
    ("move it", "below the 0.7 needed"),
    ("take a deep breath", "no object"),
    ("fetch it from the shelf", "no object"),
    ("bring me the cup and the hammer", "two objects, 'cup' and 'hammer'"),
    ("bring the table", "'table', but a surface cannot be grasped"),
    ("put away the toolbox", "'toolbox', but a container cannot be grasped"),
    ("put the hammer into the shelf", "'shelf', but a surface is not a container"),
    ("store the mug in the shelf", "'shelf', but a surface is not a container"),
    ("take the cup from the table or the shelf", "two sources"),
    ("fetch the cup from the door", "nothing lies on a fixture"),
    ("bring the hammer to the toolbox", "hands the object to the person"),
    ("bring\nme\tthe cup and\n\nthe hammer", "two objects"),
]


def _normal(sentence: str) -> str:
    return " ".join(tasks.tokens(sentence))


def test_paper_example_gives_the_papers_goals():
    task = tasks.parse_task("take the spray bottle and hand it to the person")
    assert task.task_class == "bring"
    assert task.object == "spraybottle"
    assert task.goals == (
        "(holding robot spraybottle)",
        "(closeto robothand hand)",
        "(holding person spraybottle)",
        "(free robot robothand)",
    )


def test_to_json_has_every_field():
    task = tasks.parse_task("put the wrench from the shelf away in the toolbox")
    assert task.to_json() == {
        "class": "putaway",
        "object": "spanner",
        "source": "shelf",
        "recipient": None,
        "destination": "toolbox",
        "goals": [
            "(clear toolbox)",
            "(holding robot spanner)",
            "(inside spanner toolbox)",
            "(free robot robothand)",
        ],
    }


def test_paraphrases_are_not_in_the_corpus_and_cover_everything():
    corpus = {_normal(s) for _, s in tasks.load_corpus()}
    assert len(PARAPHRASES) >= 25
    assert not [s for s, *_ in PARAPHRASES if _normal(s) in corpus]
    for cls in tasks.CLASSES:
        assert {o for _, c, o, _ in PARAPHRASES if c == cls} == set(tasks.ITEMS)
    assert {s for *_, s in PARAPHRASES} >= {"table", "shelf", None}


@pytest.mark.parametrize(("sentence", "cls", "obj", "source"), PARAPHRASES)
def test_paraphrase(sentence, cls, obj, source):
    task = tasks.parse_task(sentence)
    assert (task.task_class, task.object, task.source) == (cls, obj, source)
    assert task.goals == tasks.goals_for(cls, obj)
    if cls == "bring":
        assert (task.recipient, task.destination) == ("person", None)
    else:
        assert (task.recipient, task.destination) == (None, "toolbox")


@pytest.mark.parametrize(("sentence", "fragment"), ERRORS)
def test_error_is_one_clear_line(sentence, fragment):
    with pytest.raises(TaskError) as caught:
        tasks.parse_task(sentence)
    message = str(caught.value)
    assert isinstance(caught.value, VexmError)
    assert "\n" not in message and "\t" not in message
    assert message.startswith('could not map "')
    assert fragment in message
    if fragment == "no task word":  # nothing understood: no class and no probability are claimed
        assert "not understood" in message and "understood class" not in message and "p=" not in message
    elif sentence.strip():
        assert "understood class '" in message


def test_tokens_drop_punctuation_and_plurals():
    assert tasks.tokens("Bookcases, BOXES! the Mugs?") == [
        "bookcase",
        "box",
        "the",
        "mug",
    ]
    assert tasks.parse_task("fetch the spanner from the shelves").source == "shelf"


def test_corpus_is_big_enough_and_has_both_classes():
    pairs = tasks.load_corpus()
    labels = [c for c, _ in pairs]
    assert len(pairs) >= 150
    assert set(labels) == set(tasks.CLASSES)
    assert min(labels.count(c) for c in tasks.CLASSES) >= 50
    assert len({_normal(s) for _, s in pairs}) == len(pairs)


def test_corpus_lines_are_checked():
    text = "# comment\n\nbring\tfetch the cup\nputaway\tstore the hammer\n"
    assert tasks.parse_corpus(text) == [
        ("bring", "fetch the cup"),
        ("putaway", "store the hammer"),
    ]
    with pytest.raises(TaskError, match=r"^x\.tsv:2: bad corpus line 'sing a song'"):
        tasks.parse_corpus("bring\tfetch the cup\nsing a song\n", "x.tsv")
    with pytest.raises(TaskError, match="x.tsv:1:"):
        tasks.parse_corpus("dance\tthe night away\n", "x.tsv")


def test_leave_one_out_accuracy():
    labels, sentences = zip(*tasks.load_corpus())
    predicted = cross_val_predict(
        tasks.make_pipeline(), list(sentences), list(labels), cv=LeaveOneOut()
    )
    accuracy = float(np.mean(predicted == np.array(labels)))
    assert accuracy >= 0.95, accuracy


def test_classifier_is_trained_once():
    assert tasks.classifier() is tasks.classifier()


# Off-topic words: no verb of TASK_WORDS; lab names and the person's words ("me") are mixed in,
# since they are what made "make me a coffee" score p=1.00 for bring.
OFF_TOPIC = """make cook bake sing dance paint sleep read write call phone email play watch wash iron fly
swim run jump think remember forget tell show explain water feed walk drive book order buy sell""".split()
FILLER = "a an the my your some please now today quickly later very nice big small red green".split()
NOUNS = "coffee tea sandwich song picture letter dog car plant kite friend weather news dinner".split()


def off_topic_sentences(n: int, seed: int) -> list[str]:
    import random

    rng = random.Random(seed)
    names = [p for names in tasks.KINDS.values() for phrases in names.values() for p in phrases]
    out = []
    while len(out) < n:
        words = [rng.choice(OFF_TOPIC)] + rng.sample(FILLER, rng.randint(0, 3)) + [rng.choice(NOUNS + names)]
        if rng.random() < 0.5:
            words.insert(1, rng.choice(["me", "us", "him", "her"]))
        sentence = " ".join(words)
        if not set(tasks.tokens(sentence)) & tasks.TASK_WORDS:  # off topic by construction
            out.append(sentence)
    return out


def test_off_topic_sentences_are_not_understood_and_claim_no_certainty(capsys):
    from vexm_bt.cli import EXIT_BAD_INPUT, main

    sentences = off_topic_sentences(40, seed=7)
    assert "make me a coffee" not in sentences
    for sentence in ["make me a coffee", *sentences]:
        assert main(["goals", sentence]) == EXIT_BAD_INPUT, sentence
        out, err = capsys.readouterr()
        assert out == "" and len(err.splitlines()) == 1, err
        assert "not understood" in err and "(fix: " in err, err
        assert "understood class" not in err and "p=" not in err, err
