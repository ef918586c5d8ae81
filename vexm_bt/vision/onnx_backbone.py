"""The detectors' shared backbone run by ONNX Runtime: the same network, about three times faster on this CPU.

The backbone (five conv stages and the FPN) is most of a frame's time; the heads (RPN, RoI
pooling, box head) stay in torch. ``vexm export onnx`` writes ``detector_backbone.onnx`` from
``detector_objects.pt`` with a manifest naming that file's checksum; the stream uses it only
when onnxruntime is installed and the checksum matches the objects file it loaded (otherwise
torch runs the backbone, and a stale file says so once on stderr).
"""

from __future__ import annotations

import datetime
import json
import sys
from collections import OrderedDict
from pathlib import Path

import numpy as np

from vexm_bt.errors import ModelFileError
from vexm_bt.vision import model_files

FILE = "detector_backbone.onnx"
MANIFEST = FILE.replace(".onnx", ".manifest.json")
OPSET = 17
EXPORT_SIZE = (240, 320)  # the camera's frame; height and width stay dynamic in the graph


def export(models_dir: Path, command: str = "") -> dict:
    """Write the ONNX backbone of ``models_dir``'s objects detector beside it; its manifest."""
    import torch

    from vexm_bt.vision.detector import LEVELS

    models_dir = Path(models_dir)
    backbone, _, objects_manifest = model_files.load_objects(models_dir)

    class Pyramid(torch.nn.Module):  # a tuple out: the ONNX graph's outputs are p2..p5 in order
        def __init__(self, inner):
            super().__init__()
            self.inner = inner

        def forward(self, rgb):
            return tuple(self.inner(rgb).values())

    path = models_dir / FILE
    names = list(LEVELS)
    torch.onnx.export(Pyramid(backbone).eval(), (torch.zeros(1, 3, *EXPORT_SIZE),), str(path), opset_version=OPSET, dynamo=False,
                      input_names=["rgb"], output_names=names, dynamic_axes={"rgb": {2: "height", 3: "width"}})
    manifest = {"file": FILE, "sha256": model_files.sha256(path), "bytes": path.stat().st_size, "command": command,
                "exported_from": model_files.WEIGHTS["objects"], "exported_from_sha256": objects_manifest["sha256"],
                "opset": OPSET, "outputs": names,
                "written": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
    (models_dir / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    return manifest


class OnnxBackbone:
    """Callable like ``detector.Backbone`` in eval mode: (1, 3, H, W) tensor -> OrderedDict p2..p5 tensors."""

    def __init__(self, session, outputs: list[str]):
        self.session = session
        self.outputs = outputs
        self.input = session.get_inputs()[0].name

    def __call__(self, x):
        import torch

        values = self.session.run(None, {self.input: x.numpy()})
        return OrderedDict((name, torch.from_numpy(np.asarray(v))) for name, v in zip(self.outputs, values))


def load(models_dir: Path, objects_sha256: str, threads: int | None = None, required: bool = False) -> OnnxBackbone | None:
    """The ONNX backbone exported from the objects file with ``objects_sha256``, or None where it cannot run
    (no onnxruntime, no file, or a file exported from other weights); ``required`` makes those errors."""
    path = Path(models_dir) / FILE
    try:
        import onnxruntime as ort
    except ImportError:
        if required:
            raise ModelFileError("needs onnxruntime", source=str(path), fix="pip install onnxruntime, or use the torch engine") from None
        return None
    if not path.is_file():
        if required:
            raise ModelFileError("not found", source=str(path), fix="write it with: vexm export onnx")
        return None
    try:
        manifest = json.loads((Path(models_dir) / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        manifest = {}
    if manifest.get("exported_from_sha256") != objects_sha256 or manifest.get("sha256") != model_files.sha256(path):
        message = f"{path}: exported from other weights than {model_files.WEIGHTS['objects']}; re-export with: vexm export onnx"
        if required:
            raise ModelFileError("exported from other weights", source=str(path), fix="re-export it with: vexm export onnx")
        print(f"warning: {message} (the backbone runs in torch meanwhile)", file=sys.stderr)
        return None
    options = ort.SessionOptions()
    # no spinning threads after a run: on a small CPU they would take the cores from the torch heads that follow
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    if threads:
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
    try:
        session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own error types for a corrupt graph
        raise ModelFileError(f"cannot be loaded ({' '.join(str(exc).split())[:160]})", source=str(path),
                             fix="re-export it with: vexm export onnx") from None
    return OnnxBackbone(session, list(manifest.get("outputs") or [o.name for o in session.get_outputs()]))
