"""The committed visual-stream models: their command-line contracts, their quality on unseen scenes, and
one clear error for every missing, corrupt or mismatched model file."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from tests.test_cli import assert_one_line_error, run_main
from vexm_bt.vision.model_files import MODELS_DIR
from vexm_bt.vision.relations import RELATIONS, TABLE_NAMES

MODEL_FILES = ("detector_objects.pt", "detector_objects.manifest.json", "detector_hands.pt", "detector_hands.manifest.json",
               "segmentation_dpm.npz", "relations.npz", "grasp_classifier.pt", "grasp_classifier.manifest.json")
ROOT = Path(__file__).resolve().parents[1]
SEEDS = "40000000:40000004"  # never used in training (see the manifests)


def test_every_model_has_a_manifest_with_its_checksum():
    from vexm_bt.vision.model_files import sha256

    for name in ("detector_objects.pt", "detector_hands.pt", "segmentation_dpm.npz", "relations.npz", "grasp_classifier.pt"):
        manifest = json.loads((MODELS_DIR / (name.rsplit(".", 1)[0] + ".manifest.json")).read_text())
        assert manifest["sha256"] == sha256(MODELS_DIR / name), name
        assert manifest["command"].startswith("vexm train "), name
        assert "seed" in manifest


def test_eval_relations_json_contract_and_quality(capsys):
    code, out, err = run_main(capsys, "eval", "relations", "--seeds", SEEDS, "--json")
    assert code == 0, err
    result = json.loads(out.strip().splitlines()[-1])
    assert set(result["relations"]) == {TABLE_NAMES[r] for r in RELATIONS}
    assert result["n"] > 100
    assert result["average"] == pytest.approx(sum(result["relations"].values()) / 13, abs=1e-3)
    # a floor under what the committed models measure (79% on 40 unseen scenes), so a broken stream fails loudly
    assert result["average"] >= 0.65
    checks = result["checks"]  # the same views read as the checks read them: the map and the depth on top
    assert set(checks["relations"]) == set(result["relations"])
    assert checks["average"] == pytest.approx(sum(checks["relations"].values()) / 13, abs=1e-3)
    assert checks["average"] >= 0.65
    # the relations the checks read from the robot's map and the depth differ; the image's alone (Found) does not
    assert checks["relations"]["Found"] == result["relations"]["Found"]


def test_eval_detector_json_contract(capsys):
    code, out, err = run_main(capsys, "eval", "detector", "--seeds", SEEDS, "--json")
    assert code == 0, err
    result = json.loads(out.strip().splitlines()[-1])
    for kind in ("objects", "hands"):
        assert 0.3 <= result[kind]["mAP50"] <= 1.0, (kind, result[kind])  # measured 0.71 / 0.54 on 40 unseen scenes
        assert all(0.0 <= v <= 1.0 for v in result[kind]["per_class"].values())
    assert {"table", "person", "cup"} <= set(result["objects"]["per_class"])


def test_bench_vision_json_contract(capsys):
    code, out, err = run_main(capsys, "bench", "vision", "--frames", "3", "--json")
    assert code == 0, err
    result = json.loads(out.strip().splitlines()[-1])
    assert result["median_ms"] > 0 and result["p95_ms"] >= result["median_ms"]
    assert set(result["parts"]) == {"backbone", "objects_heads", "hands_heads", "perception", "relations"}
    assert sum(p["median_ms"] for p in result["parts"].values()) == pytest.approx(result["median_ms"], rel=0.5)


@pytest.fixture
def models_copy(tmp_path) -> Path:
    folder = tmp_path / "models"
    folder.mkdir()
    for name in MODEL_FILES:
        shutil.copy(MODELS_DIR / name, folder / name)
    return folder


@pytest.mark.parametrize(("name", "damage", "rebuild"), [
    ("detector_objects.pt", "missing", "vexm train detector"),
    ("detector_objects.pt", "corrupt", "vexm train detector"),
    ("detector_hands.pt", "corrupt", "vexm train hands"),
    ("detector_hands.manifest.json", "mismatched", "vexm train hands"),
    ("segmentation_dpm.npz", "corrupt", "vexm train dpm"),
    ("relations.npz", "missing", "vexm train relations"),
    ("relations.npz", "corrupt", "vexm train relations"),
    ("grasp_classifier.pt", "corrupt", "vexm train grasp"),
])
def test_bad_model_files_give_one_line_naming_the_file_and_the_rebuild(models_copy, capsys, name, damage, rebuild):
    path = models_copy / name
    if damage == "missing":
        path.unlink()
    elif damage == "corrupt":
        path.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    else:  # the hands heads claim another backbone
        manifest = json.loads(path.read_text())
        manifest["backbone_sha256"] = "0" * 64
        path.write_text(json.dumps(manifest))
    code, _, err = run_main(capsys, "run", str(ROOT / "trees" / "bring_object.yaml"), "--world", "sim", "--models", str(models_copy), "--quiet")
    assert_one_line_error(code, err, name.split(".")[0], rebuild)  # the weights or the manifest beside them
