"""Stand-in device classes for registry tests: they record what the registry gives them and connect to nothing."""

from __future__ import annotations

import dataclasses

from vexm_bt.drivers.base import BaseLimits, Device, FlagConnection


class _Fake(FlagConnection, Device):
    pass


class FakeSimDevice(_Fake):
    """Shaped like the simulator's devices: a scene without default, then keyword options."""

    def __init__(self, scene, limits: BaseLimits | None = None, cruise_linear: float = 0.8, seed: int = 0):
        self.scene, self.limits, self.cruise_linear, self.seed = scene, limits or BaseLimits(), cruise_linear, seed


@dataclasses.dataclass
class FakeConfig:
    gain: float = 1.0


class FakeConfigured(_Fake):
    """Has its own Config and a from_config that takes context."""

    Config = FakeConfig

    def __init__(self, config: FakeConfig, world=None):
        self.config, self.world = config, world

    @classmethod
    def from_config(cls, config: FakeConfig, world=None) -> FakeConfigured:
        return cls(config, world)
