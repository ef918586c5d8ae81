"""The backbone in ONNX Runtime gives the torch backbone's detections; a stale or broken file never runs."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from vexm_bt.errors import ModelFileError  # noqa: E402
from vexm_bt.vision import onnx_backbone  # noqa: E402
from vexm_bt.vision.detect import Detectors  # noqa: E402
from vexm_bt.vision.model_files import MODELS_DIR  # noqa: E402

FILES = ("detector_objects.pt", "detector_objects.manifest.json", "detector_hands.pt", "detector_hands.manifest.json",
         onnx_backbone.FILE, onnx_backbone.MANIFEST)


def _frames(n: int) -> list[np.ndarray]:
    pytest.importorskip("pybullet")
    from vexm_bt.dataset.views import sample_views
    from vexm_bt.sim.render import CameraModel

    views = sample_views(range(40_000_100, 40_000_100 + n), np.random.default_rng(3), CameraModel(), views_per_scene=1)
    return [v.rgb.copy() for v in views]


def test_the_committed_onnx_backbone_belongs_to_the_committed_detector():
    manifest = json.loads((MODELS_DIR / onnx_backbone.MANIFEST).read_text())
    objects = json.loads((MODELS_DIR / "detector_objects.manifest.json").read_text())
    assert manifest["exported_from_sha256"] == objects["sha256"]
    assert manifest["command"].startswith("vexm export onnx")


def test_both_engines_find_the_same_boxes():
    fast, slow = Detectors(engine="onnx", threads=1), Detectors(engine="torch", threads=1)
    assert (fast.engine, slow.engine) == ("onnx", "torch")
    for rgb in _frames(3):
        a, b = fast.detect(rgb), slow.detect(rgb)
        assert a.classes == b.classes
        assert np.allclose(a.boxes, b.boxes, atol=0.05) and np.allclose(a.scores, b.scores, atol=1e-3)
        assert np.allclose(a.features, b.features, atol=1e-3)


@pytest.fixture
def models_copy(tmp_path):
    for name in FILES:
        shutil.copy(MODELS_DIR / name, tmp_path / name)
    return tmp_path


def test_a_file_exported_from_other_weights_falls_back_to_torch_with_a_warning(models_copy, capsys):
    manifest = json.loads((models_copy / onnx_backbone.MANIFEST).read_text())
    manifest["exported_from_sha256"] = "0" * 64
    (models_copy / onnx_backbone.MANIFEST).write_text(json.dumps(manifest))
    assert Detectors(models_copy, engine="auto").engine == "torch"
    assert "re-export with: vexm export onnx" in capsys.readouterr().err
    with pytest.raises(ModelFileError, match="exported from other weights"):
        Detectors(models_copy, engine="onnx")


def test_a_corrupt_or_missing_file_is_one_clear_error_when_onnx_is_asked_for(models_copy):
    path = models_copy / onnx_backbone.FILE
    path.write_bytes(path.read_bytes()[:1000])
    manifest = json.loads((models_copy / onnx_backbone.MANIFEST).read_text())
    from vexm_bt.vision.model_files import sha256

    manifest["sha256"] = sha256(path)  # the checksum matches: the graph itself is broken
    (models_copy / onnx_backbone.MANIFEST).write_text(json.dumps(manifest))
    with pytest.raises(ModelFileError, match="cannot be loaded"):
        Detectors(models_copy, engine="onnx")
    path.unlink()
    assert Detectors(models_copy, engine="auto").engine == "torch"
    with pytest.raises(ModelFileError, match="vexm export onnx"):
        Detectors(models_copy, engine="onnx")
