"""`vexm sim dataset` and `vexm sim view` through the CLI."""

from __future__ import annotations

import json

from vexm_bt import cli


def test_sim_dataset_writes_images_and_annotations(tmp_path, capsys):
    out = tmp_path / "data"
    assert cli.main(["sim", "dataset", "--n", "2", "--seed", "5", "--out", str(out)]) == 0
    coco = json.loads((out / "annotations.json").read_text())
    assert len(coco["images"]) == 2
    assert coco["annotations"], "no object annotated in two lab images"
    assert len(list((out / "rgb").glob("*.png"))) == 2 and len(list((out / "depth").glob("*.png"))) == 2
    assert "wrote 2 images" in capsys.readouterr().out


def test_sim_view_writes_rgb_and_depth_pngs(tmp_path):
    out = tmp_path / "views"
    assert cli.main(["sim", "view", "--seed", "2", "--out", str(out)]) == 0
    rgb, depth = sorted(out.glob("*_rgb.png")), sorted(out.glob("*_depth.png"))
    assert rgb and len(rgb) == len(depth)


def test_sim_commands_refuse_bad_arguments(tmp_path, capsys):
    assert cli.main(["sim", "dataset", "--n", "0", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--n must be an integer from 1" in err[0]
    file = tmp_path / "a_file"
    file.write_text("x")
    assert cli.main(["sim", "view", "--out", str(file)]) == 2
    assert "not a folder" in capsys.readouterr().err
    assert cli.main(["sim", "dataset", "--out", str(tmp_path)]) == 2  # --n is required
