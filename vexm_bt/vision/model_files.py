"""The detectors' files in ``models/``: plain state_dicts (torch.load(weights_only=True)), a config and a manifest.

``detector_objects.pt`` holds the backbone and the objects heads; ``detector_hands.pt`` only the
hands heads, with the checksum of the objects file whose frozen backbone they were trained on,
so a hands file never runs on a backbone it does not belong to.
"""

from __future__ import annotations

import datetime
import hashlib
import json
from pathlib import Path

import torch

from vexm_bt.errors import ModelFileError

MODELS_DIR = Path(__file__).resolve().parents[2] / "models"
WEIGHTS = {"objects": "detector_objects.pt", "hands": "detector_hands.pt"}
REBUILD = {"objects": "vexm train detector (then vexm train hands)", "hands": "vexm train hands"}


def resume_name(kind: str) -> str:
    return WEIGHTS[kind].replace(".pt", ".resume.pt")


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def save_model(out_dir: Path, kind: str, backbone, heads, config: dict, metrics: dict, command: str) -> dict:
    """Write the weights and the manifest (file, sha256, command, seed, config, metrics); returns the manifest."""
    out_dir = Path(out_dir)
    path = out_dir / WEIGHTS[kind]
    state = {f"heads.{k}": v for k, v in heads.state_dict().items()}
    extra = {}
    if kind == "objects":
        state.update({f"backbone.{k}": v for k, v in backbone.state_dict().items()})
    else:
        extra["backbone_sha256"] = sha256(out_dir / WEIGHTS["objects"])
    torch.save(state, path)
    manifest = {"file": path.name, "sha256": sha256(path), "bytes": path.stat().st_size, "command": command,
                "seed": config["seed"], "classes": list(heads.classes), "config": config, "metrics": metrics,
                "written": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"), **extra}
    (out_dir / path.name.replace(".pt", ".manifest.json")).write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    return manifest


def _read(path: Path, kind: str) -> tuple[dict, dict]:
    fix = f"rebuild it with: {REBUILD[kind]}"
    if not path.is_file():
        raise ModelFileError(f"{kind} detector weights not found", source=str(path), fix=fix)
    return read_weights(path, fix)


def read_weights(path: Path, fix: str) -> tuple[dict, dict]:
    """A torch state_dict and the manifest beside it (``NAME.manifest.json``), the checksum checked first:
    a ModelFileError naming the file and ``fix`` for a missing manifest, a damaged file or one that is not
    tensors (loaded with ``weights_only``: no pickled code)."""
    manifest_path = path.with_name(path.name.replace(".pt", ".manifest.json"))
    try:
        manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ModelFileError("the manifest beside the weights is missing", source=str(manifest_path), fix=fix) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"unreadable manifest ({exc})", source=str(manifest_path), fix=fix) from None
    if not isinstance(manifest, dict):
        raise ModelFileError("unreadable manifest (not a JSON object)", source=str(manifest_path), fix=fix)
    if manifest.get("sha256") != sha256(path):
        raise ModelFileError("the weights do not match their manifest's checksum (corrupt or replaced)", source=str(path), fix=fix)
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for a bad file
        raise ModelFileError(f"not a readable weights file ({type(exc).__name__})", source=str(path), fix=fix) from None
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ModelFileError("holds no state_dict of tensors", source=str(path), fix=fix)
    return state, manifest


def _fill(module, state: dict, prefix: str, path: Path, kind: str) -> None:
    part = {k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)}
    try:
        module.load_state_dict(part)
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[0]
        raise ModelFileError(f"the weights do not fit this code's {kind} detector ({first})", source=str(path),
                             fix=f"rebuild it with: {REBUILD[kind]}") from None


def check_classes(manifest: dict, path: Path, kind: str) -> None:
    """A detector's classes (its manifest's, in its own order) must be the ones the language names now: a
    model trained before an object was added or renamed would answer for the wrong things."""
    from vexm_bt.vision.detector import HAND_CLASSES, OBJECT_CLASSES

    expected = set(OBJECT_CLASSES if kind == "objects" else HAND_CLASSES)
    got = manifest.get("classes")
    if not isinstance(got, list) or set(got) != expected or len(got) != len(expected):
        extra, missing = sorted(set(got or ()) - expected), sorted(expected - set(got or ()))
        raise ModelFileError(f"was trained on other classes than the lab's language names (extra {extra}, missing {missing})",
                             source=str(path), fix=f"retrain it with: {REBUILD[kind]}")


def load_objects(models_dir: Path | None = None):
    """(backbone, objects heads, manifest), in eval mode; raises ModelFileError for a missing, corrupt or mismatched file."""
    from vexm_bt.vision.detector import TEST_PROPOSALS, Backbone, DetectorHeads

    path = Path(models_dir or MODELS_DIR) / WEIGHTS["objects"]
    state, manifest = _read(path, "objects")
    check_classes(manifest, path, "objects")
    backbone = Backbone()
    heads = DetectorHeads(tuple(manifest.get("classes", ())), channels=backbone.out_channels, proposals_test=TEST_PROPOSALS["objects"])
    _fill(backbone, state, "backbone.", path, "objects")
    _fill(heads, state, "heads.", path, "objects")
    return backbone.eval(), heads.eval(), manifest


def load_hands(models_dir: Path | None = None, objects_manifest: dict | None = None, channels: int | None = None):
    """(hands heads, manifest); the objects file beside it must be the one they were trained on."""
    from vexm_bt.vision.detector import FEATURE_CHANNELS, TEST_PROPOSALS, DetectorHeads

    folder = Path(models_dir or MODELS_DIR)
    path = folder / WEIGHTS["hands"]
    state, manifest = _read(path, "hands")
    objects_sha = (objects_manifest or {}).get("sha256") or sha256(folder / WEIGHTS["objects"])
    if manifest.get("backbone_sha256") != objects_sha:
        raise ModelFileError(f"was trained on another backbone than {WEIGHTS['objects']}'s", source=str(path),
                             fix="retrain it with: vexm train hands")
    check_classes(manifest, path, "hands")
    heads = DetectorHeads(tuple(manifest.get("classes", ())), channels=channels or FEATURE_CHANNELS,
                          proposals_test=TEST_PROPOSALS["hands"])
    _fill(heads, state, "heads.", path, "hands")
    return heads.eval(), manifest
