"""The simulated lab's scenes: built from scenes/lab.yaml, varied by seed, arranged to match a problem's :init."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

pytest.importorskip("pybullet")

from vexm_bt.atoms import Atom, parse_literal  # noqa: E402
from vexm_bt.errors import VexmError  # noqa: E402
from vexm_bt.sim import robot as rb  # noqa: E402
from vexm_bt.sim.drivers import SimArm, to_jaco  # noqa: E402
from vexm_bt.sim.layout import make_layout  # noqa: E402
from vexm_bt.sim.scene import build_scene  # noqa: E402
from vexm_bt.sim.truth import Truth  # noqa: E402

PROBLEMS = Path(__file__).resolve().parents[1] / "domains" / "pddl" / "lab" / "problems"


def init_atoms(problem: str) -> list[Atom]:
    text = (PROBLEMS / f"{problem}.pddl").read_text()
    block = text[text.index("(:init") + len("(:init"): text.index("(:goal")]
    return [parse_literal(m).atom for m in re.findall(r"\([a-z-]+(?: [a-z-]+)+\)", block)]


@pytest.mark.parametrize("seed", [0, 1, 2, 7])
@pytest.mark.parametrize("problem", ["bring-hammer-shelf", "putaway-spanner-table"])
def test_scene_matches_the_problem_init(problem, seed):
    atoms = init_atoms(problem)
    scene = build_scene(seed, atoms)
    try:
        state = Truth(scene).state()
        missing = [str(a) for a in atoms if a not in state]
        assert not missing, f"seed {seed}: {missing}"
        # the object lies where the atom says, physically: on the shelf's boards or the table's top
        for atom in atoms:
            if atom.predicate == "on":
                item, surface = atom.args
                lo, _ = scene.aabb(item)
                heights = [s.z for s in scene.layout.props[surface].supports()]
                assert min(abs(lo[2] - z) for z in heights) < 0.03
    finally:
        scene.close()


def test_seeds_vary_the_layout_and_one_seed_repeats_it():
    a, b, c = make_layout(3), make_layout(4), make_layout(3)
    assert (a.props["table"].x, a.robot, a.lighting) == (c.props["table"].x, c.robot, c.lighting)
    assert a.props["table"].x != b.props["table"].x
    assert a.robot != b.robot and a.lighting != b.lighting
    assert {n: (p.x, p.y) for n, p in a.items.items()} != {n: (p.x, p.y) for n, p in b.items.items()}


def test_scene_has_the_lab_and_its_things():
    scene = build_scene(5)
    try:
        names = set(scene.names())
        assert {"table", "shelf", "toolbox", "chair", "tvmonitor", "door", "floor", "wall", "person", "hand",
                "robot", "robothand", "spraybottle", "screwdriver", "hammer", "cup", "bottle", "spanner"} <= names
        fp = scene.robot.footprint()
        assert (2 * fp.hx, 2 * fp.hy) == pytest.approx((0.455, 0.381))  # the P3-DX
    finally:
        scene.close()


def test_init_atoms_can_put_things_in_hands_inside_and_the_robot_at_a_landmark():
    atoms = [Atom("holding", ("robot", "cup")), Atom("holding", ("person", "bottle")), Atom("inside", ("spanner", "toolbox")),
             Atom("clear", ("toolbox",)), Atom("closeto", ("robot", "table")), Atom("infront", ("robot", "table")),
             Atom("on", ("hammer", "floor")), Atom("on", ("screwdriver", "chair"))]
    scene = build_scene(2, atoms)
    try:
        truth = Truth(scene)
        assert [a for a in atoms if not truth.holds(a)] == []
        assert not truth.holds(Atom("free", ("robot", "robothand"))) and not truth.holds(Atom("empty", ("toolbox",)))
    finally:
        scene.close()


def test_unknown_place_in_the_init_is_a_clear_error():
    with pytest.raises(VexmError, match="sofa"):
        make_layout(0, [Atom("on", ("hammer", "sofa"))])


def test_stow_and_start_poses_respect_the_jaco_limits():
    scene = build_scene(0)
    try:
        assert SimArm(scene).check_joints(to_jaco(rb.STOW)) is None
        assert scene.robot.arm_stowed()
    finally:
        scene.close()
