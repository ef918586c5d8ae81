"""Robot YAML loading: good files build devices; each bad file gives a one-line VexmError with file and line."""

from __future__ import annotations

import importlib
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from vexm_bt.drivers.jaco_rosbridge import JacoRosbridge
from vexm_bt.drivers.p2os import P2OSBase
from vexm_bt.drivers.ptu46 import PTU46
from vexm_bt.drivers.registry import REGISTRY, load_robot, parse_robot
from vexm_bt.errors import VexmError

ROOT = Path(__file__).resolve().parents[1]
FAKE = "tests.emulators.fake_devices:FakeSimDevice"
SIM_AS_FAKE = {**REGISTRY, **{(role, "sim"): FAKE for role in ("base", "arm", "pan_tilt", "camera")}}


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "robot.yaml"
    path.write_text(textwrap.dedent(text).lstrip("\n"))
    return path


def error_of(path: Path, registry=SIM_AS_FAKE, **context) -> VexmError:
    with pytest.raises(VexmError) as info:
        load_robot(path, registry, **context)
    assert "\n" not in str(info.value)
    return info.value


# ------------------------------------------------------------ good files


def test_lab_hw_builds_the_real_drivers():
    devices = load_robot(ROOT / "robots" / "lab_hw.yaml", SIM_AS_FAKE, scene=None)
    assert set(devices) == {"base", "arm", "pan_tilt", "camera"}
    base, arm, head = devices["base"], devices["arm"], devices["pan_tilt"]
    assert isinstance(base, P2OSBase) and isinstance(arm, JacoRosbridge) and isinstance(head, PTU46)
    assert not any(d.is_connected for d in devices.values())
    assert base.config.port == "/dev/ttyUSB0" and base.config.move_linear == 0.3
    assert base.limits.max_linear == 0.5 and base.limits.max_distance == 3.0
    assert base.clip_velocity(2.0, -5.0) == (0.5, -1.0)  # the YAML limits are what the driver enforces
    assert arm.config.robot_name == "j2n6s300" and arm.config.port == 9090 and arm.prefix == "/j2n6s300_driver"
    assert head.limits.tilt_min == -0.7 and head.limits.pan_max == pytest.approx(math.radians(159))  # default kept
    assert head.check_angles(0.0, 0.6) is not None


def test_lab_sim_against_the_simulator_signatures():
    try:
        importlib.import_module("vexm_bt.sim.drivers")
    except Exception as exc:  # not written yet, or mid-edit by its owner
        pytest.skip(f"simulator drivers not importable: {type(exc).__name__}")
    specs = parse_robot(ROOT / "robots" / "lab_sim.yaml")  # keys checked against the real constructors
    assert {s.type for s in specs.values()} == {"sim"}
    assert specs["base"].config.limits.max_linear == 0.5 and specs["base"].config.cruise_linear == 0.4
    assert specs["arm"].config.limits is None  # left out: the simulator's own default applies
    assert specs["arm"].line == 8  # the line of the role key


def test_sim_style_classes_get_context_and_keyword_options(tmp_path):
    path = write(tmp_path, """
        base: {type: sim, limits: {max_angular: 0.5}, cruise_linear: 0.3}
        camera: {type: sim}
    """)
    devices = load_robot(path, SIM_AS_FAKE, scene="the scene")
    base, camera = devices["base"], devices["camera"]
    assert base.scene == "the scene" and base.cruise_linear == 0.3
    assert base.limits.max_angular == 0.5 and base.limits.max_linear == 1.2  # unnamed limits keep defaults
    assert camera.scene == "the scene" and camera.seed == 0 and camera.cruise_linear == 0.8


def test_sim_style_class_without_its_context(tmp_path):
    path = tmp_path / "robot.yaml"
    path.write_text("# sim\nbase: {type: sim}\n")
    err = error_of(path)
    assert "base (sim) needs 'scene'" in str(err) and err.line == 2 and "load_robot" in err.fix


def test_own_config_and_from_config(tmp_path):
    reg = {**SIM_AS_FAKE, ("base", "sim"): "tests.emulators.fake_devices:FakeConfigured"}
    base = load_robot(write(tmp_path, "base: {type: sim, gain: 2}\n"), reg, world="w")["base"]
    assert base.config.gain == 2.0 and base.world == "w"


def test_registry_names_sim_drivers_without_importing_them():
    assert REGISTRY[("base", "sim")] == "vexm_bt.sim.drivers:SimBase"
    assert REGISTRY[("camera", "sim")] == "vexm_bt.sim.drivers:SimCamera"
    assert REGISTRY[("pan_tilt", "ptu46")] == "vexm_bt.drivers.ptu46:PTU46"


def test_loading_imports_no_hardware_library():
    code = ("import sys; from vexm_bt.drivers.registry import load_robot, REGISTRY;"
            "reg = {**REGISTRY, ('camera', 'sim'): 'tests.emulators.fake_devices:FakeSimDevice'};"
            "load_robot('robots/lab_hw.yaml', reg, scene=None);"
            "print(sorted(m for m in ('serial', 'roslibpy', 'twisted', 'autobahn') if m in sys.modules))")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_tuple_and_int_fields(tmp_path):
    path = write(tmp_path, """
        arm: {type: jaco-rosbridge, port: 9091, tool_orientation: [0, 0, 0, 1]}
    """)
    arm = load_robot(path)["arm"]
    assert arm.config.port == 9091 and arm.config.tool_orientation == (0.0, 0.0, 0.0, 1.0)


# ------------------------------------------------------------ bad files: one line, file and line


def test_missing_file(tmp_path):
    err = error_of(tmp_path / "nope.yaml")
    assert str(err).startswith(f"{tmp_path / 'nope.yaml'}: robot file not found")
    assert "fix:" in str(err)


@pytest.mark.parametrize("text, line, words", [
    ("base: {type: p2os\narm: {type: sim}\n", 2, "bad YAML"),
    ("base: {type: sim}\n\nwheels: {type: sim}\n", 3, "unknown role 'wheels'"),
    ("base:\n  type: roomba\n", 2, "unknown base type 'roomba'"),
    ("base:\n  type: p2os\n  port: /dev/ttyUSB0\n  speed: 3\n", 4, "unknown key 'speed' in base (p2os)"),
    ("base:\n  type: p2os\n  limits:\n    max_linear: fast\n", 4, "base (p2os).limits.max_linear must be a number, got 'fast'"),
    ("base:\n  type: p2os\n  limits: {max_linear: yes}\n", 3, "must be a number"),
    ("base:\n  type: p2os\n  limits:\n    top_speed: 1\n", 4, "unknown key 'top_speed' in base (p2os).limits"),
    ("base:\n  type: p2os\n  baud: 9600.5\n", 3, "baud must be an integer"),
    ("base:\n  port: /dev/ttyUSB0\n", 2, "base has no 'type'"),
    ("base: {type: sim}\nbase: {type: sim}\n", 2, "duplicate key 'base'"),
    ("- base\n- arm\n", 1, "must be a mapping of roles"),
    ("", 1, "robot file is empty"),
    ("pan_tilt: ptu46\n", 1, "pan_tilt must be a mapping"),
    ("pan_tilt: {type: ptu46, limits: 3}\n", 1, "limits must be a mapping"),
    ("arm:\n  type: jaco-rosbridge\n  tool_orientation: [1, 0, 0]\n", 3, "must have 4 items"),
    ("arm:\n  type: jaco-rosbridge\n  transport: zmq\n", 1, "transport must be asyncio or twisted"),
    ("base:\n  type: p2os\n  port: [a, b]\n", 3, "must be a single value"),
])
def test_bad_files_name_file_and_line(tmp_path, text, line, words):
    path = tmp_path / "robot.yaml"
    path.write_text(text)
    err = error_of(path)
    assert str(err).startswith(f"{path}:{line}: "), str(err)
    assert words in str(err)
    assert err.line == line and err.source == str(path) and err.fix


def test_unknown_type_lists_the_choices(tmp_path):
    err = error_of(write(tmp_path, "arm: {type: ur5}\n"))
    assert "use one of jaco-rosbridge, sim" in str(err)


def test_driver_module_that_cannot_load(tmp_path):
    reg = {**SIM_AS_FAKE, ("base", "sim"): "vexm_bt.no_such_module:Base"}
    err = error_of(write(tmp_path, "base: {type: sim}\n"), reg)
    assert "cannot load driver vexm_bt.no_such_module:Base" in str(err) and err.line == 1
