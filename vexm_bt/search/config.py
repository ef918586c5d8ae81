"""Hyperparameters of the visual-search policy and its training: one typed dataclass, saved beside every checkpoint."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from vexm_bt.search.starts import START_KINDS

TRAIN_LAYOUTS_START = 0  # layout seeds [0, train_layouts) are the only ones training sees
VAL_LAYOUTS_START = 500_000  # checkpoint selection during training
TEST_LAYOUTS_START = 1_000_000  # the held-out layouts `evaluate` reports on


@dataclasses.dataclass
class SearchConfig:
    """Everything that decides a trained search policy; ``to_json``/``from_json`` round-trip it."""

    seed: int = 1
    """Base seed: worker ``rank`` seeds torch, numpy and its environment with ``seed + rank``."""
    workers: int = 2
    """Hogwild training processes (A3C's asynchronous actor-learners)."""
    envs_per_worker: int = 4
    """Environments each worker steps in lockstep, batched through one forward pass: the network costs
    the same for four as for one on a CPU, so this buys throughput (1 is the A3C of the paper)."""
    total_steps: int = 1_000_000
    """Environment steps over all workers after which training stops."""
    time_limit_s: float = 1680.0
    """Wall-clock budget of one training call in seconds (0: none); whichever of it and total_steps runs out first ends
    training. 28 minutes keeps the shipped training, validation included, within 30 on a 2-core machine."""
    n_steps: int = 10
    """Steps of one rollout before an update (t_max of Mnih et al.); a rollout runs across episode ends."""
    gamma: float = 0.95
    """Discount: below the usual 0.99 so a target found sooner is worth clearly more within 30 steps."""
    lr: float = 7e-4
    """RMSProp step size at the start."""
    anneal_lr: bool = True
    """Anneal the step size linearly to 0 over the training (steps or time, whichever is further on), as async_deep_reinforce does."""
    rmsprop_alpha: float = 0.99
    """Decay of the running mean of squared gradients, g = alpha g + (1 - alpha) grad^2."""
    rmsprop_eps: float = 1e-5
    """Added to g under the square root: theta -= lr grad / sqrt(g + eps). async_deep_reinforce's 0.1 damps
    this small network's small gradients to a crawl; 1e-5 keeps the update normalised."""
    grad_clip: float = 40.0
    """Largest global gradient norm of one update."""
    entropy_beta: float = 0.01
    """Weight of the policy's entropy bonus in the actor loss (exploration)."""
    value_coef: float = 0.5
    """Weight of the critic loss against the actor loss."""
    hidden: int = 128
    """Width of the fully connected layer and of the LSTM."""
    channels: tuple[int, int, int] = (16, 32, 32)
    """Output channels of the three convolutions over the mental map."""
    map_width: int = 64
    """Width of the mental map the policy sees (pixels)."""
    map_height: int = 48
    """Height of the mental map the policy sees (pixels)."""
    max_steps: int = 30
    """Step limit of one search episode."""
    drop_prob: float = 0.1
    """Chance a visible object's detection is missing from a map (with ``recall_pixels``: furniture only)."""
    recall_pixels: float = 0.0
    """With it, an item or the person is in a map (and the target found) with the visual stream's recall for its visible
    pixels: sigmoid(ln(pixels / recall_pixels) / recall_slope), the same draw for the same view of an episode, as the
    deterministic detector gives. 0: the old rule (``min_pixels`` and ``drop_prob``), under which a spanner of 30 px counts
    as found where the lab's detector sees none below 50. Measured by ``python -m vexm_bt.search.recall``."""
    recall_slope: float = 0.73
    """The spread of that recall curve, in ln pixels."""
    box_jitter: float = 0.05
    """Standard deviation of each box edge's noise, as a share of the box's size."""
    min_pixels: float = 30.0
    """Visible pixels (of the 320x240 camera image) an object needs to be detected."""
    show_floor: bool = True
    """Draw the visible floor in the mental map (the lab language's "floor"): it tells the policy where the head points."""
    step_cost: float = 0.0
    """Reward subtracted on steps that do not find the target (0: the discount alone rewards speed)."""
    starts: tuple[str, ...] = START_KINDS
    """Start kinds drawn uniformly for training episodes."""
    train_layouts: int = 500
    """Number of lab layouts training draws from: seeds TRAIN_LAYOUTS_START ... + train_layouts - 1."""
    eval_every: int = 50_000
    """Steps between evaluations on the validation layouts (and checkpoints)."""
    eval_episodes: int = 80
    """Validation episodes per evaluation, spread over the start kinds."""

    def to_json(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, data: dict) -> SearchConfig:
        """A config from its JSON form; unknown or badly typed fields raise ValueError."""
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(fields))
        if unknown:
            raise ValueError(f"unknown field {unknown[0]!r}")
        values = {}
        for name, value in data.items():
            default = getattr(cls(), name)
            if isinstance(default, tuple):
                if not isinstance(value, (list, tuple)):
                    raise ValueError(f"field {name!r} should be a list")
                value = tuple(value)
            elif isinstance(default, bool):
                if not isinstance(value, bool):
                    raise ValueError(f"field {name!r} should be true or false")
            elif isinstance(default, (int, float)):
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ValueError(f"field {name!r} should be a number")
                value = type(default)(value)
            values[name] = value
        return cls(**values)

    def save(self, path: Path | str) -> None:
        Path(path).write_text(json.dumps(self.to_json(), indent=2) + "\n", encoding="utf-8")

    @classmethod
    def load(cls, path: Path | str) -> SearchConfig:
        return cls.from_json(json.loads(Path(path).read_text(encoding="utf-8")))

    def layout_seeds(self) -> range:
        """The layout seeds training may use."""
        return range(TRAIN_LAYOUTS_START, TRAIN_LAYOUTS_START + self.train_layouts)

    def env_kwargs(self) -> dict:
        """The environment's settings, for :class:`vexm_bt.search.env.SearchEnv`."""
        return {
            "max_steps": self.max_steps,
            "map_size": (self.map_width, self.map_height),
            "drop_prob": self.drop_prob,
            "recall": (self.recall_pixels, self.recall_slope) if self.recall_pixels > 0 else None,
            "box_jitter": self.box_jitter,
            "min_pixels": self.min_pixels,
            "step_cost": self.step_cost,
            "floor": self.show_floor,
        }
