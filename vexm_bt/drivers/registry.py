"""Robot YAML files -> device objects, with hardware libraries imported only for chosen types.

A robot file names one device per role by its ``type:`` key::

    base: {type: p2os, port: /dev/ttyUSB0, limits: {max_linear: 0.5}}
    arm: {type: jaco-rosbridge, host: localhost, port: 9090, robot_name: j2n6s300}
    pan_tilt: {type: ptu46, port: /dev/ttyUSB1}
    camera: {type: xtion-rosbridge, host: localhost, port: 9090}

Each (role, type) maps to a ``"module:Class"`` string. The entry's other keys fill a config
dataclass; unknown keys and wrong value types are refused with a one-line
:class:`~vexm_bt.errors.VexmError` naming the file and line. The config dataclass is:

* ``Class.Config`` when the class defines one (the hardware drivers): the device is built as
  ``Class.from_config(config, **context)`` if it has that classmethod, else ``Class(config)``;
* otherwise one derived from the constructor's keyword parameters (the simulator's
  ``SimBase(scene, limits=None, cruise_linear=0.8, ...)``): the device is built as
  ``Class(**context, **fields)``, where ``context`` gives the parameters without defaults
  (``load_robot(path, scene=scene)``); fields the YAML leaves out keep the constructor's default.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import importlib
import inspect
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml
from yaml.constructor import SafeConstructor
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from vexm_bt import textfiles, yamlfiles
from vexm_bt.drivers.base import Device
from vexm_bt.errors import VexmError

ROLES = ("base", "arm", "pan_tilt", "camera")
EXTRAS = ("map", "truth", "odometry")  # top-level keys that are not devices (see parse_robot_extras)
ODOMETRY_FRAMES = ("world", "start")

REGISTRY: dict[tuple[str, str], str] = {
    ("base", "sim"): "vexm_bt.sim.drivers:SimBase",
    ("base", "p2os"): "vexm_bt.drivers.p2os:P2OSBase",
    ("arm", "sim"): "vexm_bt.sim.drivers:SimArm",
    ("arm", "jaco-rosbridge"): "vexm_bt.drivers.jaco_rosbridge:JacoRosbridge",
    ("pan_tilt", "sim"): "vexm_bt.sim.drivers:SimPanTilt",
    ("pan_tilt", "ptu46"): "vexm_bt.drivers.ptu46:PTU46",
    ("camera", "sim"): "vexm_bt.sim.drivers:SimCamera",
    ("camera", "xtion-rosbridge"): "vexm_bt.drivers.xtion_rosbridge:XtionRosbridge",
}


@dataclasses.dataclass
class DeviceSpec:
    """One parsed device entry: what to build and with which config."""

    role: str
    type: str
    target: str
    config: Any
    line: int


# ------------------------------------------------------------- public API


def load_robot(path: str | Path, registry: Mapping[tuple[str, str], str] | None = None,
               **context: Any) -> dict[str, Device]:
    """Build the (not yet connected) devices a robot YAML file names, keyed by role.

    ``context`` (e.g. ``scene=`` for the simulator) fills constructor parameters that have no default.
    """
    devices: dict[str, Device] = {}
    for role, spec in parse_robot(path, registry).items():
        devices[role] = _construct(spec, context, str(path))
    return devices


def config_class(cls: type) -> type:
    """The config dataclass of a device class: its own ``Config`` or one derived from its signature."""
    own = getattr(cls, "Config", None)
    return own if own is not None else _signature_config(cls)


@functools.cache
def _signature_config(cls: type) -> type:
    try:
        hints = typing.get_type_hints(cls.__init__)
    except Exception:  # an annotation that only exists under TYPE_CHECKING: take values as they come
        hints = {}
    fields = [(p.name, hints.get(p.name, Any), dataclasses.field(default_factory=functools.partial(copy.deepcopy, p.default)))
              for p in _keyword_params(cls) if p.default is not p.empty]
    return dataclasses.make_dataclass(f"{cls.__name__}Config", fields)


def _keyword_params(cls: type) -> list[inspect.Parameter]:
    kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    return [p for p in inspect.signature(cls).parameters.values() if p.kind in kinds]


def _construct(spec: DeviceSpec, context: dict[str, Any], src: str) -> Device:
    cls = resolve(spec.target, source=src, line=spec.line)
    if getattr(cls, "Config", None) is not None:
        build = getattr(cls, "from_config", None)
        return build(spec.config, **context) if build is not None else cls(spec.config)
    needed = [p.name for p in _keyword_params(cls) if p.default is p.empty]
    missing = [n for n in needed if n not in context]
    if missing:
        raise VexmError(f"{spec.role} ({spec.type}) needs '{missing[0]}', which a robot file cannot give", source=src,
                        line=spec.line, fix=f"pass {missing[0]}=... to load_robot")
    kwargs = {f.name: getattr(spec.config, f.name) for f in dataclasses.fields(spec.config)}
    return cls(**{n: context[n] for n in needed}, **kwargs)


def parse_robot(path: str | Path, registry: Mapping[tuple[str, str], str] | None = None) -> dict[str, DeviceSpec]:
    """Read and check a robot YAML file; import the driver modules but connect nothing."""
    reg = REGISTRY if registry is None else registry
    src = str(path)
    root = _compose(Path(path))
    if not isinstance(root, MappingNode):
        raise VexmError("a robot file must be a mapping of roles to devices", source=src, line=_line(root),
                        fix=f"write e.g. 'base: {{type: sim}}'; roles: {', '.join(ROLES)}")
    specs: dict[str, DeviceSpec] = {}
    for key, value in _pairs(root, src):
        role = key.value
        if role in EXTRAS:
            continue  # not a device: parse_robot_extras reads it
        if role not in ROLES:
            raise VexmError(f"unknown role '{role}'", source=src, line=_line(key),
                            fix=f"roles are {', '.join(ROLES)}; other keys: {', '.join(EXTRAS)}")
        specs[role] = _parse_device(role, value, reg, src, _line(key))
    return specs


@dataclasses.dataclass
class TruthSpec:
    """Where a backend that knows the ground truth publishes it (std_msgs/String JSON over rosbridge)."""

    host: str = "localhost"
    port: int = 9090
    topic: str = "/vexm/truth"


@dataclasses.dataclass
class RobotExtras:
    """A robot file's keys beside its devices.

    ``map``: the lab's map file, relative to the robot file (:mod:`vexm_bt.robot.lab_map`);
    ``truth``: the ground-truth topic, where the backend offers one (the emulated robot);
    ``odometry``: ``world`` (the default: the base's odometry frame is the map's) or ``start``
    (the odometry starts at zero where the map's ``robot_start`` is, as a Pioneer's does at power-on).
    """

    map: Path | None = None
    map_line: int | None = None
    truth: TruthSpec | None = None
    odometry: str = "world"
    source: str = ""


def parse_robot_extras(path: str | Path) -> RobotExtras:
    """Read a robot file's ``map``, ``truth`` and ``odometry`` keys (each optional)."""
    src = str(path)
    root = _compose(Path(path))
    out = RobotExtras(source=src)
    if not isinstance(root, MappingNode):
        return out  # parse_robot says what is wrong
    for key, value in _pairs(root, src):
        if key.value == "map":
            if not isinstance(value, ScalarNode) or not str(value.value).strip():
                raise VexmError("map must be a file path", source=src, line=_line(value), fix="write 'map: lab_map.yaml' (relative to this file)")
            out.map = (Path(path).parent / str(value.value)).resolve()
            out.map_line = _line(value)
        elif key.value == "truth":
            if not isinstance(value, MappingNode):
                raise VexmError("truth must be a mapping", source=src, line=_line(value),
                                fix="write 'truth: {host: localhost, port: 9090, topic: /vexm/truth}'")
            out.truth = _build(TruthSpec, _pairs(value, src), _line(key), "truth", src)
        elif key.value == "odometry":
            text = value.value if isinstance(value, ScalarNode) else None
            if text not in ODOMETRY_FRAMES:
                raise VexmError(f"odometry must be one of {', '.join(ODOMETRY_FRAMES)}, got {text!r}", source=src,
                                line=_line(value), fix="world: odometry is the map's frame; start: it starts at the map's robot_start")
            out.odometry = text
    return out


def resolve(target: str, *, source: str | None = None, line: int | None = None) -> type:
    """Import ``"module:Class"`` and return the class."""
    module_name, _, attr = target.partition(":")
    try:
        return getattr(importlib.import_module(module_name), attr)
    except Exception as exc:  # ImportError, a missing class, or a driver module that does not even compile
        raise VexmError(f"cannot load driver {target}: {' '.join(str(exc).split())}", source=source, line=line,
                        fix="install the driver's packages (pyserial, roslibpy) or pick another type") from None


# ------------------------------------------------------------- parsing


def _compose(path: Path) -> Node | None:
    src = str(path)
    text = textfiles.read_text(path, "robot file", missing_fix="check the path; examples live in robots/")
    try:
        root = yamlfiles.compose(text, src)
    except yaml.MarkedYAMLError as exc:
        problem, line = yamlfiles.describe_error(exc)
        raise VexmError(f"bad YAML: {problem}", source=src, line=line, fix="fix the YAML syntax (indentation, colons, brackets)") from None
    except yaml.YAMLError as exc:
        raise VexmError(f"bad YAML: {yamlfiles.describe_error(exc)[0]}", source=src, fix="fix the YAML syntax") from None
    if root is None:
        raise VexmError("robot file is empty", source=src, line=1, fix=f"name a device per role: {', '.join(ROLES)}")
    return root


def _parse_device(role: str, node: Node, reg: Mapping[tuple[str, str], str], src: str, line: int | None) -> DeviceSpec:
    known = sorted(t for r, t in reg if r == role)
    if not isinstance(node, MappingNode):
        raise VexmError(f"{role} must be a mapping with a 'type' key", source=src, line=_line(node),
                        fix=f"write '{role}: {{type: {known[0] if known else 'sim'}}}'")
    pairs = _pairs(node, src)
    type_pair = next(((k, v) for k, v in pairs if k.value == "type"), None)
    if type_pair is None:
        raise VexmError(f"{role} has no 'type'", source=src, line=_line(node), fix=f"add 'type:' with one of {', '.join(known)}")
    type_node = type_pair[1]
    dtype = type_node.value if isinstance(type_node, ScalarNode) else None
    if (role, dtype) not in reg:
        raise VexmError(f"unknown {role} type '{dtype}'", source=src, line=_line(type_node), fix=f"use one of {', '.join(known)}")
    target = reg[(role, dtype)]
    cls = resolve(target, source=src, line=_line(type_node))
    config_cls = config_class(cls)
    rest = [(k, v) for k, v in pairs if k.value != "type"]
    config = _build(config_cls, rest, line, f"{role} ({dtype})", src)
    return DeviceSpec(role, dtype, target, config, line)


def _build(cls: type, pairs: list[tuple[ScalarNode, Node]], line: int | None, where: str, src: str) -> Any:
    """Fill dataclass ``cls`` from mapping pairs, checking names and types; ``line`` is the owning key's."""
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    hints = typing.get_type_hints(cls)
    values: dict[str, Any] = {}
    for key, value in pairs:
        name = key.value
        if name not in fields:
            raise VexmError(f"unknown key '{name}' in {where}", source=src, line=_line(key),
                            fix=f"use one of {', '.join(['type', *fields])}")
        values[name] = _convert(hints[name], value, f"{where}.{name}", src, _line(key))
    missing = [n for n, f in fields.items() if n not in values and f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING]
    if missing:
        raise VexmError(f"{where} needs '{missing[0]}'", source=src, line=line, fix=f"add '{missing[0]}:'")
    try:
        return cls(**values)
    except (ValueError, TypeError) as exc:  # the config's own checks (__post_init__)
        raise VexmError(f"bad {where}: {exc}", source=src, line=line, fix="correct the value") from None


def _convert(hint: Any, node: Node, where: str, src: str, key_line: int | None) -> Any:
    """Convert a YAML node to the Python type ``hint``; refuse what does not fit."""
    if dataclasses.is_dataclass(hint):
        if not isinstance(node, MappingNode):
            raise VexmError(f"{where} must be a mapping", source=src, line=_line(node), fix=f"write '{where.rsplit('.', 1)[-1]}: {{...}}'")
        return _build(hint, _pairs(node, src), key_line, where, src)
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if type(None) in args and node.tag == "tag:yaml.org,2002:null":
            return None
        inner = [a for a in args if a is not type(None)]
        return _convert(inner[0], node, where, src, key_line)
    if origin in (tuple, list):
        if not isinstance(node, SequenceNode):
            raise VexmError(f"{where} must be a list", source=src, line=_line(node), fix="write it as [a, b, ...]")
        item = args[0] if args else Any
        if origin is tuple and args and args[-1] is not Ellipsis and len(args) != len(node.value):
            raise VexmError(f"{where} must have {len(args)} items, got {len(node.value)}", source=src, line=_line(node),
                            fix=f"give {len(args)} values")
        fixed = origin is tuple and args and args[-1] is not Ellipsis
        items = [_convert(args[i] if fixed else item, n, f"{where}[{i}]", src, _line(n)) for i, n in enumerate(node.value)]
        return tuple(items) if origin is tuple else items
    if hint is Any:
        return SafeConstructor().construct_object(node, deep=True)
    if not isinstance(node, ScalarNode):
        raise VexmError(f"{where} must be a single value", source=src, line=_line(node), fix="write a plain value")
    value = SafeConstructor().construct_object(node)
    if hint is float and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if hint is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if hint is bool and isinstance(value, bool):
        return value
    if hint is str and isinstance(value, str):
        return value
    if hint is str and isinstance(value, int | float) and not isinstance(value, bool):
        return str(value)  # e.g. a robot name like 300 that YAML read as a number
    names = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}
    raise VexmError(f"{where} must be {names.get(hint, getattr(hint, '__name__', str(hint)))}, got {node.value!r}",
                    source=src, line=_line(node), fix="correct the value")


def _pairs(node: MappingNode, src: str) -> list[tuple[ScalarNode, Node]]:
    """The mapping's (key, value) pairs; keys must be unique plain strings."""
    seen: set[str] = set()
    for key, _ in node.value:
        if not isinstance(key, ScalarNode):
            raise VexmError("keys must be plain names", source=src, line=_line(key), fix="use a plain word as the key")
        if key.value in seen:
            raise VexmError(f"duplicate key '{key.value}'", source=src, line=_line(key), fix="keep one of them")
        seen.add(key.value)
    return list(node.value)


def _line(node: Node | None) -> int | None:
    return node.start_mark.line + 1 if node is not None and node.start_mark is not None else None
