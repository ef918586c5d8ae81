"""The lab's objects are named once, in the lab language file's ``objects``: every part of the code that
lists them reads them from there, the domain's problems agree with it, and a bad section is one line."""

from __future__ import annotations

from pathlib import Path

import pytest

from vexm_bt.errors import ModelFileError, VexmError
from vexm_bt.planning.language import read_objects
from vexm_bt.planning.session import PlanningSession
from vexm_bt.planning.vocabulary import LAB_LANGUAGE, lab

ROOT = Path(__file__).resolve().parents[1]
LAB = ROOT / "domains" / "pddl" / "lab"


def test_every_list_of_the_labs_objects_is_the_vocabulary():
    from vexm_bt import tasks
    from vexm_bt.dataset.views import ITEM_CLASSES, LANDMARK_CLASSES
    from vexm_bt.search.scene import ITEM_CLASSES as SEARCH_ITEMS
    from vexm_bt.sim import layout, props, truth
    from vexm_bt.vision import grasp, relations
    from vexm_bt.vision.detector import OBJECT_CLASSES
    from vexm_bt.vision.mental_map import CLASSES, PALETTE

    v = lab()
    assert v.items == ITEM_CLASSES == SEARCH_ITEMS == relations.ITEMS == grasp.CLASSES[1:]
    assert set(props.ITEMS) == set(v.items) and set(props.ITEM_MASS) == set(v.items)  # every item has a body
    assert LANDMARK_CLASSES == v.landmarks and OBJECT_CLASSES == (*v.items, *v.landmarks, "person", "distractor")
    assert truth.SURFACES == relations.SURFACES == v.surfaces and truth.OPENABLE == relations.OPENABLE == v.openable
    assert {n for n, k in layout.KINDS.items() if k != "human"} == set(v.landmarks)
    assert set(tasks.KIND_OF) == {n for names in v.phrases.values() for n in names}
    # the mental map keeps its own order (the trained policy reads its classes by index) but colours every thing
    assert set(CLASSES) == {*v.items, *v.landmarks, "person", "robothand", "hand"} and set(PALETTE) == set(CLASSES)


@pytest.mark.parametrize("problem", sorted((LAB / "problems").glob("*.pddl"))[::5], ids=lambda p: p.stem)  # they share their objects
def test_the_lab_problems_objects_are_named_with_their_types(problem):
    session = PlanningSession(LAB / "domain.pddl", problem)
    names = {name: kind for kind, group in session.language.objects.items() for name in group}
    for obj in session.problem.all_objects:
        if obj.name in ("robothand", "hand"):  # effectors: the hands are not things in the room
            continue
        assert obj.name in names, obj.name
        kind = names[obj.name]
        t = obj.type
        ancestors = set()
        while t is not None:
            ancestors.add(t.name)
            t = t.father
        assert kind in ancestors, (obj.name, kind, ancestors)


BAD = [
    ("objects:\n  gadget:\n    cup: cup\n", "'gadget' is not a type of the domain"),
    ("objects:\n  item:\n    cup: cup\n  surface:\n    cup: mug\n", "object 'cup' is listed under 'item' and 'surface'"),
    ("objects:\n  item:\n    cup: [cup]\n", "object 'cup': its phrases must be a text"),
    ("objects:\n  item: [cup]\n", "objects of type 'item' must be a mapping"),
    ("objects:\n  item:\n    cup: cup\nopenable: [door]\n", "openable must list objects named under 'objects'"),
    ("colours: {}\n", "unknown key 'colours'"),
]


@pytest.mark.parametrize(("text", "message"), BAD, ids=[m for _, m in BAD])
def test_a_bad_objects_section_is_one_line_naming_the_file(tmp_path, text, message):
    for name in ("domain.pddl", "bring-cup-table.pddl"):
        src = LAB / name if name == "domain.pddl" else LAB / "problems" / name
        (tmp_path / name).write_text(src.read_text())
    (tmp_path / "language.yaml").write_text(text)
    with pytest.raises(VexmError) as info:
        PlanningSession(tmp_path / "domain.pddl", tmp_path / "bring-cup-table.pddl")
    assert message in str(info.value) and "\n" not in str(info.value) and str(tmp_path / "language.yaml") in str(info.value)


def test_the_vocabulary_reads_its_file_and_phrases_are_normalised(tmp_path):
    path = tmp_path / "language.yaml"
    path.write_text("objects:\n  item:\n    Cup: ' Coffee   Mug ,cup'\n")
    objects, openable = read_objects(path)
    assert objects == {"item": {"cup": ("coffee mug", "cup")}} and openable == ()
    assert read_objects(LAB_LANGUAGE)[0]["item"] == {n: lab().phrases["item"][n] for n in lab().items}


def test_a_detector_trained_on_other_classes_is_refused_at_load(tmp_path):
    from vexm_bt.vision import model_files

    manifest = {"classes": ["cup", "table"]}
    with pytest.raises(ModelFileError) as info:
        model_files.check_classes(manifest, tmp_path / "detector_objects.pt", "objects")
    assert "other classes than the lab's language names" in str(info.value) and "vexm train" in str(info.value)
    from vexm_bt.vision.detector import OBJECT_CLASSES

    model_files.check_classes({"classes": list(reversed(OBJECT_CLASSES))}, tmp_path / "x.pt", "objects")  # its own order is fine
