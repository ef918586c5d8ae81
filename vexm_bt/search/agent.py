"""The trained search policy as the tree uses it: ``SearchAgent.load(path)``, then ``act(observation, state)``.

Weights are a plain ``state_dict`` loaded with ``torch.load(weights_only=True)``; the
config JSON beside them (same name, ``.json``) says how to build the network.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Sequence
from pathlib import Path

import torch

from vexm_bt.errors import ModelFileError
from vexm_bt.search.config import SearchConfig
from vexm_bt.search.model import SearchNet, State, observation_tensors

DEFAULT_PATH = Path(__file__).resolve().parents[2] / "models" / "search_policy.pt"
REBUILD = "rebuild it with: python -m vexm_bt.search.train --out models/"


def config_path_for(weights: Path | str) -> Path:
    return Path(weights).with_suffix(".json")


class SearchAgent:
    """A recurrent policy over mental maps: the LSTM state is the caller's to keep between steps."""

    def __init__(self, model: SearchNet, config: SearchConfig, greedy: bool = False, seed: int = 0, temperature: float = 1.0):
        self.model = model.eval()
        self.config = config
        self.greedy = greedy
        self.temperature = temperature  # below 1 sharpens the policy towards its best action; greedy is the limit
        self.generator = torch.Generator().manual_seed(seed)

    @classmethod
    def load(cls, path: Path | str = DEFAULT_PATH, greedy: bool = False, seed: int = 0, temperature: float = 1.0) -> SearchAgent:
        """Load weights and their config; a missing, corrupt or mismatched file raises ModelFileError."""
        path = Path(path)
        cfg_path = config_path_for(path)
        if not path.is_file():
            raise ModelFileError("search policy weights not found", source=str(path), fix=REBUILD)
        if not cfg_path.is_file():
            raise ModelFileError(f"the config of {path.name} is missing", source=str(cfg_path), fix=REBUILD)
        try:
            config = SearchConfig.from_json(json.loads(cfg_path.read_text(encoding="utf-8")))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, ValueError, TypeError) as exc:
            raise ModelFileError(f"unreadable search policy config: {exc}", source=str(cfg_path), fix=REBUILD) from None
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # torch warns about foreign pickles before refusing them
                weights = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:  # torch raises several unrelated types for a damaged file
            raise ModelFileError(f"not a readable weights file ({type(exc).__name__})", source=str(path), fix=REBUILD) from None
        if not isinstance(weights, dict) or not all(isinstance(v, torch.Tensor) for v in weights.values()):
            raise ModelFileError("holds no state_dict of tensors", source=str(path), fix=REBUILD)
        try:
            model = SearchNet.from_config(config)
            model.load_state_dict(weights)
        except (RuntimeError, ValueError, TypeError) as exc:
            first = str(exc).strip().splitlines()
            raise ModelFileError(
                f"weights do not match the network its config describes: {' '.join(first[:2])}", source=str(path), fix=REBUILD
            ) from None
        return cls(model, config, greedy, seed, temperature)

    def initial_state(self) -> State:
        return self.model.initial_state()

    @torch.no_grad()
    def act(self, observation: dict, state: State | None = None, info: dict | None = None,
            allowed: Sequence[int] | None = None) -> tuple[int, State]:
        """The next egocentric action (an index into ``vexm_bt.search.env.ACTIONS``) and the new state; ``allowed``:
        the actions it may choose from (the policy's distribution renormalised over them)."""
        logits, _, state = self.model(*observation_tensors(observation), state if state is not None else self.initial_state())
        if allowed is not None:
            mask = torch.full_like(logits, float("-inf"))
            mask[:, list(allowed)] = 0.0
            logits = logits + mask
        if self.greedy:
            return int(logits.argmax(dim=1).item()), state
        probs = torch.softmax(logits / self.temperature, dim=1)
        return int(torch.multinomial(probs, 1, generator=self.generator).item()), state


_MODELS: dict[tuple, tuple] = {}  # (path, mtime, size) -> (network, config): a world per seed need not re-read the file


def load_agent(path: Path | str | None = None, seed: int = 0, greedy: bool = False) -> SearchAgent:
    """The search agent from ``path`` (``models/search_policy.pt`` when None), seeded; raises ModelFileError."""
    path = Path(path) if path is not None else DEFAULT_PATH
    try:
        stat = path.stat()
        key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    except OSError:
        key = None  # missing: let load() name the problem
    if key is None or key not in _MODELS:
        agent = SearchAgent.load(path, greedy=greedy, seed=seed)
        if key is not None:
            _MODELS[key] = (agent.model, agent.config)
        return agent
    model, config = _MODELS[key]
    return SearchAgent(model, config, greedy=greedy, seed=seed)
