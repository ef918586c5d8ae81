"""Only the simulator's own world-building modules need pybullet: the search environment, the lab's layout and
shapes, the camera model and the robot's skills import without it."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

BLOCK = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("pybullet", "pybullet_utils"):
            raise ImportError("pybullet is not installed")
sys.meta_path.insert(0, Block())
"""


@pytest.mark.parametrize("module", ["vexm_bt.search.env", "vexm_bt.search.scene", "vexm_bt.sim.layout", "vexm_bt.sim.render",
                                    "vexm_bt.robot.skills", "vexm_bt.worlds.check_focus"])
def test_imports_without_pybullet(module):
    done = subprocess.run([sys.executable, "-c", BLOCK + f"import {module}"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-400:]


def test_building_the_world_still_says_what_is_missing():
    done = subprocess.run([sys.executable, "-c", BLOCK + "import vexm_bt.sim.scene"], capture_output=True, text=True, timeout=120)
    assert done.returncode != 0 and "pybullet is not installed" in done.stderr


def test_the_shapes_rotations_are_pybullets():
    p = pytest.importorskip("pybullet")
    from vexm_bt.sim.shapes import euler_matrix, euler_quat

    rng = np.random.default_rng(0)
    for rpy in rng.uniform(-np.pi, np.pi, (50, 3)):
        q, ref = np.array(euler_quat(rpy)), np.array(p.getQuaternionFromEuler(rpy))
        assert np.allclose(q, ref, atol=1e-9) or np.allclose(-q, ref, atol=1e-9)
        assert np.allclose(np.ravel(euler_matrix(rpy)), p.getMatrixFromQuaternion(ref), atol=1e-9)
