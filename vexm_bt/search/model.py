"""The A3C-LSTM network: convolutions over the mental map, an LSTM, a softmax policy head and a value head."""

from __future__ import annotations

import torch
from torch import nn

from vexm_bt.search.config import SearchConfig
from vexm_bt.search.env import ACTIONS
from vexm_bt.vision.mental_map import CLASSES

State = tuple[torch.Tensor, torch.Tensor]


def _normalised(layer: nn.Linear, std: float) -> nn.Linear:
    # rows of unit norm times std (pytorch-a3c): a small policy init starts near uniform
    with torch.no_grad():
        w = torch.randn_like(layer.weight)
        layer.weight.copy_(w * std / w.norm(dim=1, keepdim=True))
        layer.bias.zero_()
    return layer


class SearchNet(nn.Module):
    """Mental map (uint8 HxWx3) + previous action + target class -> action logits, value, LSTM state."""

    def __init__(
        self,
        map_size: tuple[int, int] = (64, 48),
        channels: tuple[int, int, int] = (16, 32, 32),
        hidden: int = 128,
        n_actions: int = len(ACTIONS),
        n_classes: int = len(CLASSES),
    ):
        super().__init__()
        c1, c2, c3 = channels
        self.conv = nn.Sequential(
            nn.Conv2d(3, c1, 4, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(c1, c2, 4, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(c2, c3, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        w, h = map_size
        with torch.no_grad():
            flat = self.conv(torch.zeros(1, 3, h, w)).shape[1]
        self.fc = nn.Linear(flat + n_actions + n_classes, hidden)
        self.lstm = nn.LSTMCell(hidden, hidden)
        self.policy = _normalised(nn.Linear(hidden, n_actions), 0.01)
        self.value = _normalised(nn.Linear(hidden, 1), 1.0)
        self.lstm.bias_ih.data.zero_()
        self.lstm.bias_hh.data.zero_()
        self.hidden = hidden

    @classmethod
    def from_config(cls, config: SearchConfig) -> SearchNet:
        return cls((config.map_width, config.map_height), tuple(config.channels), config.hidden)

    def initial_state(self, batch: int = 1) -> State:
        return torch.zeros(batch, self.hidden), torch.zeros(batch, self.hidden)

    def features(self, maps: torch.Tensor, prev_action: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """Inputs of the LSTM for a batch of steps; ``maps`` (N, H, W, 3) uint8, the one-hots (N, n)."""
        x = maps.permute(0, 3, 1, 2).float() / 255.0
        return torch.relu(self.fc(torch.cat([self.conv(x), prev_action, target], dim=1)))

    def forward(
        self, maps: torch.Tensor, prev_action: torch.Tensor, target: torch.Tensor, state: State
    ) -> tuple[torch.Tensor, torch.Tensor, State]:
        """One step for a batch of B episodes: logits (B, A), values (B,), the new state."""
        h, c = self.lstm(self.features(maps, prev_action, target), state)
        return self.policy(h), self.value(h).squeeze(1), (h, c)

    def unroll(
        self, maps: torch.Tensor, prev_action: torch.Tensor, target: torch.Tensor, state: State, first: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, State]:
        """T steps of B episodes at once: ``maps`` (T, B, H, W, 3); logits (T, B, A), values (T, B), the last state.

        ``first`` (T, B) marks steps that begin a new episode: the LSTM state is zeroed before them.
        """
        t_len, batch = maps.shape[:2]
        feats = self.features(maps.flatten(0, 1), prev_action.flatten(0, 1), target.flatten(0, 1)).view(t_len, batch, -1)
        h, c = state
        outs = []
        for t in range(t_len):
            if first is not None:
                keep = (~first[t]).float().unsqueeze(1)
                h, c = h * keep, c * keep
            h, c = self.lstm(feats[t], (h, c))
            outs.append(h)
        out = torch.stack(outs)
        return self.policy(out), self.value(out).squeeze(-1), (h, c)


def observation_tensors(observation: dict) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One environment observation as a batch of one."""
    return (
        torch.from_numpy(observation["map"]).unsqueeze(0),
        torch.from_numpy(observation["prev_action"]).unsqueeze(0),
        torch.from_numpy(observation["target"]).unsqueeze(0),
    )
