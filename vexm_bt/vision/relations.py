"""Relation probabilities from perceived objects (paper eq. 3): P(R_s | ob_i, ob_j) = z_s(i, j) p(ob_i) p(ob_j).

* nu_s, the configuration probability: a small network per relation reads the geometry of
  the segmented boxes (vexm_bt/vision/geometry.py: heights, horizontal arrangement, bearings
  and ranges from the viewer, the nine volume-volume configurations) and the two objects'
  classes. It is trained on simulator scenes with the classes balanced, so it says how much
  more the configuration fits the relation holding than not, whatever the relation's base rate.
* lambda_s(i, j), the semantics: per relation, how often R_s(ob_i, ob_j) held in the training
  scenes when both were in view (an N x N co-occurrence matrix), factorised by a Bayesian NMF whose
  rank is chosen by ARD (vexm_bt/vision/nmf.py); the low-rank reconstruction is the prior mean
  that the pair's own counts then update (a Beta-style posterior mean), so a strong link stays
  strong, a rarely seen pair leans on what similar pairs do.
* z_s, "the element-wise normalised product of the two": we read each as a distribution over
  {holds, does not hold} and normalise their product, z = nu lambda / (nu lambda + (1 - nu)(1 - lambda)):
  the posterior when nu is a likelihood under equal priors and lambda the prior. (Normalising
  across relations instead would make On and CloseTo compete, though both may hold.)

Two relations need no network: Found is p(ob) itself (eq. 1), and Free is the hands model's
probability that the hand is empty. Holding combines the hand's holding probability with the
network's reading of the hand and the item together.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.errors import ModelFileError
from vexm_bt.planning.vocabulary import lab
from vexm_bt.vision.geometry import pair_features, unary_features
from vexm_bt.vision.grasp import CLOSE, HOLDS, at_hand, holding_probability
from vexm_bt.vision.mental_map import CLASSES
from vexm_bt.vision.perception import Perception, near_gripper

RELATIONS = ("closeto", "found", "free", "holding", "inside", "on", "infront", "left", "right", "under", "behind", "clear", "empty")
TABLE_NAMES = {"closeto": "CloseTo", "found": "Found", "free": "Free", "holding": "Holding", "inside": "Inside", "on": "On",
               "infront": "InFront", "left": "Left", "right": "Right", "under": "Under", "behind": "Behind", "clear": "Clear",
               "empty": "Empty"}
ENTITIES = ("robot", *CLASSES)  # rows and columns of the co-occurrence matrices
AGENT_HAND = {"robot": "robothand", "person": "hand"}
FILE = "relations.npz"
REBUILD = "vexm train relations"
LAMBDA_RANGE = (0.2, 0.8)  # a prior from random views is weak evidence about one execution state: at most 4:1 either way


def _onehot(name: str) -> np.ndarray:
    v = np.zeros(len(ENTITIES))
    if name in ENTITIES:
        v[ENTITIES.index(name)] = 1.0
    return v


def _context(p: Perception, name: str) -> np.ndarray:
    """What else is around: the nearest other detected landmark and the nearest item lying on the floor."""
    near_landmark, near_floor_item = 5.0, 5.0
    for other, obj in p.objects.items():
        if other == name or not obj.geometry.has_points:
            continue
        pts = obj.geometry.points
        near = float(np.percentile(np.hypot(pts[:, 0], pts[:, 1]), 3))
        if other in ("table", "shelf", "chair", "toolbox", "door", "tvmonitor", "person"):
            near_landmark = min(near_landmark, near)
        elif other not in ("floor", "robothand", "hand") and float(np.percentile(pts[:, 2], 3)) < 0.06:
            near_floor_item = min(near_floor_item, near)
    return np.array([near_landmark, near_floor_item])


def arguments(atom: Atom) -> tuple[str, str]:
    """The two entities whose objects the relation reads (unary relations read one twice)."""
    args = atom.args
    if atom.predicate == "holding":
        return AGENT_HAND.get(args[0], args[0]), args[1]
    if atom.predicate == "free":
        return args[1], args[1]
    return args[0], args[-1]


def net_key(atom: Atom) -> str:
    """Which network reads an atom: one per relation, and a second for CloseTo between the two hands
    (a pair of objects, where CloseTo(robot, x) reads one object from the robot)."""
    if atom.predicate == "closeto" and atom.args[0] != "robot":
        return "closeto_pair"
    return atom.predicate


def features(atom: Atom, p: Perception, inside_of: dict[str, float] | None = None) -> np.ndarray | None:
    """The network's input for an atom, or None when a needed object is not perceived (or it needs no network)."""
    pred = atom.predicate
    if pred in ("found", "free"):
        return None
    a, b = arguments(atom)
    if pred in ("infront", "clear", "empty") or (pred == "closeto" and a == "robot"):
        obj = p.objects.get(b)
        if obj is None:
            return None
        extra = [max((inside_of or {}).values(), default=0.0)] if pred == "empty" else []
        return np.concatenate([unary_features(obj.geometry, p.image_size), _context(p, b), _onehot(b), extra])
    oa, ob = p.objects.get(a), p.objects.get(b)
    if oa is None or ob is None or a == b:
        return None
    extra = [oa.holding if oa.holding is not None else 0.5] if pred == "holding" else []
    if (a, b) not in p.pair_cache:
        p.pair_cache[(a, b)] = np.concatenate([pair_features(oa.geometry, ob.geometry, p.pose, p.image_size), _onehot(a), _onehot(b)])
    return np.concatenate([p.pair_cache[(a, b)], extra])


class RelationModel:
    """The per-relation networks (arrays: mean, scale, weights, biases) and lambda matrices."""

    def __init__(self, nets: dict[str, dict[str, np.ndarray]], lambdas: dict[str, np.ndarray], info: dict):
        self.nets, self.lambdas, self.info = nets, lambdas, info

    # ------------------------------------------------------------ files
    def save(self, path: Path) -> None:
        arrays = {"info": np.array(json.dumps(self.info))}
        for rel, net in self.nets.items():
            arrays.update({f"net/{rel}/{k}": v for k, v in net.items()})
        arrays.update({f"lambda/{rel}": m for rel, m in self.lambdas.items()})
        np.savez(path, **arrays)

    @classmethod
    def load(cls, path: Path) -> RelationModel:
        path = Path(path)
        fix = f"rebuild it with: {REBUILD}"
        if not path.is_file():
            raise ModelFileError("relation model not found", source=str(path), fix=fix)
        try:
            with np.load(path, allow_pickle=False) as data:
                info = json.loads(str(data["info"]))
                nets: dict[str, dict[str, np.ndarray]] = {}
                lambdas = {}
                for key in data.files:
                    kind, _, rest = key.partition("/")
                    if kind == "net":
                        rel, _, name = rest.partition("/")
                        nets.setdefault(rel, {})[name] = data[key]
                    elif kind == "lambda":
                        lambdas[rest] = data[key]
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            raise ModelFileError(f"unreadable relation model ({type(exc).__name__}: {exc})", source=str(path), fix=fix) from None
        if info.get("entities") != list(ENTITIES):
            raise ModelFileError("the relation model was built for other object classes", source=str(path), fix=fix)
        for rel in RELATIONS:
            if rel not in lambdas or lambdas[rel].shape != (len(ENTITIES), len(ENTITIES)):
                raise ModelFileError(f"the relation model has no prior for '{rel}'", source=str(path), fix=fix)
        return cls(nets, lambdas, info)

    # ------------------------------------------------------------ eq. 3
    def nu(self, rel: str, x: np.ndarray) -> float:
        net = self.nets[rel]
        h = (x - net["mean"]) / net["scale"]
        layers = sorted(k for k in net if k.startswith("W"))
        for i, name in enumerate(layers):
            h = h @ net[name] + net[f"b{name[1:]}"]
            if i < len(layers) - 1:
                h = np.maximum(h, 0.0)
        return float(1 / (1 + np.exp(-np.clip(h[0], -30, 30))))

    def prior(self, atom: Atom) -> float:
        a, b = atom.args[0], atom.args[-1]
        if a not in ENTITIES or b not in ENTITIES:
            return 0.5
        return float(self.lambdas[atom.predicate][ENTITIES.index(a), ENTITIES.index(b)])

    def probabilities(self, atoms: Iterable[Atom], p: Perception) -> dict[Atom, float]:
        """P(R_s | ob_i, ob_j) for each atom (eq. 3); unknown predicates get 0."""
        atoms = list(atoms)
        out: dict[Atom, float] = {}
        inside_cache: dict[str, dict[str, float]] = {}
        for atom in sorted(atoms, key=lambda a: a.predicate == "empty"):  # empty reads the inside probabilities
            pred = atom.predicate
            if pred not in RELATIONS:
                out[atom] = 0.0
                continue
            a, b = arguments(atom)
            p_objects = p.prob(a) * p.prob(b) if a != b else p.prob(a)
            if pred == "found":
                out[atom] = p.prob(atom.args[1])
                continue
            at_gripper = _person_hand_at_gripper(atom, p)
            if at_gripper is not None:  # the person's hand in the crop of the robot's (grasp.py)
                out[atom] = at_gripper
                continue
            if pred == "holding":
                hand = p.objects.get(AGENT_HAND.get(atom.args[0], ""))
                if hand is not None and hand.arm_empty:  # the arm says the hand holds nothing
                    out[atom] = 0.0
                    continue
                if hand is not None and hand.grasp is not None:  # what the hand's crop shows (grasp.py)
                    item = p.objects.get(atom.args[1])
                    out[atom] = hand.prob * holding_probability(hand.grasp, atom.args[1], item.box if item else None,
                                                                item.prob if item else 0.0, hand.box)
                    continue
            if pred == "closeto" and atom.args == ("robothand", "hand"):
                hand = p.objects.get("robothand")
                if hand is not None and hand.grasp is not None and CLOSE in hand.grasp:  # the hand's crop (grasp.py)
                    out[atom] = hand.prob * hand.grasp[CLOSE]
                    continue
            if pred == "free":
                hand = p.objects.get(atom.args[1])
                if hand is None or hand.holding is None or AGENT_HAND.get(atom.args[0]) != atom.args[1]:
                    out[atom] = 0.0
                elif atom.args[1] == "hand" and _at_a_holding_gripper(hand, p):
                    out[atom] = hand.prob  # what it is seen holding is the item the robot's fingers stopped on
                else:
                    out[atom] = hand.prob * (1 - hand.holding)
                continue
            inside_of = None
            if pred == "empty":
                if b not in inside_cache:
                    items = [n for n in p.objects if n not in ENTITIES[:1] and n not in ("floor", "robothand", "hand", b)]
                    inside_cache[b] = self.probabilities([Atom("inside", (n, b)) for n in items], p)
                inside_of = {k.args[0]: v for k, v in inside_cache[b].items()}
            x = features(atom, p, inside_of)
            key = net_key(atom)
            if x is None or key not in self.nets:
                out[atom] = 0.0
                continue
            nu = self.nu(key, x)
            lam = self.prior(atom)
            z = nu * lam / (nu * lam + (1 - nu) * (1 - lam))
            out[atom] = z * p_objects
        return out


ITEMS = lab().items
SURFACES = lab().surfaces
CONTAINERS = lab().containers
OPENABLE = lab().openable


def _person_hand_at_gripper(atom: Atom, p) -> float | None:
    """Free(person, hand) and Holding(person, x) where the crop of the robot's hand shows the person's hand at the
    gripper (P(close) >= 0.5); None elsewhere (the hands detector's person's hand says). Free(person, hand) =
    p(robothand) P(close) - P(given) (see :func:`given_at_gripper`): their hand at the gripper, holding nothing;
    Holding(person, x) = P(given) p(x) for an item the detector
    finds at either hand (a robot that let go draws its hand back, so the item is at the person's hand beside
    the crop)."""
    if atom.predicate not in ("free", "holding") or atom.args[0] != "person":
        return None
    given = given_at_gripper(p)
    if given is None:
        return None
    own = p.objects["robothand"]
    if atom.predicate == "free":
        return own.prob * own.grasp[CLOSE] - given if atom.args[1] == "hand" else None
    item, person_hand = p.objects.get(atom.args[1]), p.objects.get("hand")
    hands = [own.box] + ([person_hand.box] if person_hand is not None else [])
    return given * item.prob if item is not None and any(at_hand(item.box, box) for box in hands) else 0.0


def _at_a_holding_gripper(person_hand, p) -> bool:
    """Whether the person's hand is seen at the robot's (its box in the robot hand's crop region; that hand out of the
    picture or hidden, at the square of HAND_SIZE round where its kinematics puts it), whose arm says its fingers
    stopped on something: what the hands detector sees that hand hold there is the robot's item. The reading of
    :func:`given_at_gripper` where the crop does not show their hand at the gripper (P(close) < 0.5)."""
    if not p.own_hand_holds:
        return False
    own = p.objects.get("robothand")
    if own is not None:
        return at_hand(person_hand.box, own.box)
    if p.own_hand is None:
        return False
    # the robot's hand out of the picture or hidden (behind the person's): where its kinematics puts it
    return near_gripper(person_hand.box, p.pose.project(p.own_hand), p.pose)


def given_at_gripper(p) -> float | None:
    """P(the person's hand at the robot's gripper holds the item there), or None where the robot hand's crop
    does not show the person's hand at the gripper (P(close) < 0.5). One item is at the gripper and it is in one
    hand: the person holds it where their hand holds something and the robot's does not,
    P(close) P(holds) P(empty) (P(empty) = 1 where the arm says its hand holds nothing). Whether the person's hand
    holds something is the more certain of the two that see it: the crop, and the hands detector's holding
    class on a person's hand it finds at the gripper (the crop read 0.29 on a hand the detector saw holding the
    cup at 1.0), and, where the arm says its own hand holds nothing, the crop's seeing an item between the fingers."""
    own = p.objects.get("robothand")
    crop = own.grasp if own is not None else None
    if crop is None or HOLDS not in crop or crop[CLOSE] < 0.5:
        return None
    if p.own_hand_holds:
        # the arm's fingers stopped on the item at the gripper: it is in the robot's hand, and the person's hand
        # there, seen holding it (the crop read the robot's hand empty at a screwdriver held out to them, and the
        # hands detector their hand holding), holds nothing yet (bring 9813 in the robot world: no hand-over began)
        return 0.0
    holds = crop[HOLDS]
    if own.arm_empty:
        # the arm's hand holds nothing: an item the crop sees between the fingers is in the other hand there (the
        # crop cannot tell whose hand holds it; it read a screwdriver at 0.98 just given, P(holds) under 0.05)
        holds = max(holds, 1.0 - crop["empty"])
    person_hand = p.objects.get("hand")
    if person_hand is not None and person_hand.holding is not None and at_hand(person_hand.box, own.box):
        holds = max(holds, person_hand.prob * person_hand.holding)
    return own.prob * crop[CLOSE] * holds * (1.0 if own.arm_empty else crop["empty"])


def candidate_atoms(names, perceived) -> list[Atom]:
    """The type-correct sensed atoms about ``names`` over the perceived objects (and the robot, the viewer)."""
    seen = set(perceived)
    items = [n for n in ITEMS if n in seen]
    others = [n for n in seen if n not in items]
    out = [Atom("found", ("robot", x)) for x in seen]
    out += [Atom("closeto", ("robot", x)) for x in seen if x not in ("robothand", "hand")]
    out += [Atom("infront", ("robot", x)) for x in others if x not in ("robothand", "hand") and x not in ITEMS]
    out += [Atom("free", (agent, hand)) for agent, hand in AGENT_HAND.items() if hand in seen]
    out += [Atom("holding", (agent, x)) for agent, hand in AGENT_HAND.items() if hand in seen for x in items]
    out += [Atom("on", (x, s)) for x in items for s in SURFACES if s in seen]
    out += [Atom("inside", (x, c)) for x in items for c in CONTAINERS if c in seen]
    out += [Atom(p, (c,)) for p, group in (("clear", OPENABLE), ("empty", CONTAINERS)) for c in group if c in seen]
    if {"robothand", "hand"} <= seen:
        out.append(Atom("closeto", ("robothand", "hand")))
    wanted = set(names)
    return [a for a in out if wanted & set(a.args)]
