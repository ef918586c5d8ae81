"""n-step returns, advantages and the A3C losses: pure functions on tensors.

For a rollout of T steps, R_t = r_t + gamma r_{t+1} + ... + gamma^(T-1-t) r_{T-1} + gamma^(T-t) V(s_T),
with V(s_T) = 0 when the episode ended. The actor loss is -sum_t (log pi(a_t|s_t) A_t + beta H(pi(.|s_t)))
with A_t = R_t - V(s_t) held constant; the critic loss is 1/2 sum_t (R_t - V(s_t))^2 (Mnih et al. 2016).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def discounted_returns(
    rewards: torch.Tensor, bootstrap: float | torch.Tensor, gamma: float, dones: torch.Tensor | None = None
) -> torch.Tensor:
    """R_t for each step of a rollout, bootstrapped from the value after it.

    Args:
        rewards: (T, ...) rewards r_0 .. r_{T-1}; trailing dimensions are independent episodes.
        bootstrap: V(s_T), the critic's value of the state after the last step (a number or one per episode).
        gamma: the discount.
        dones: (T, ...) true where the episode ended after that step: the return does not reach past it.
    """
    rewards = rewards.float()
    ended = torch.zeros_like(rewards, dtype=torch.bool) if dones is None else dones.bool()
    out = torch.empty_like(rewards)
    running = torch.as_tensor(bootstrap, dtype=rewards.dtype).detach().expand_as(rewards[0]).clone()
    for t in range(rewards.shape[0] - 1, -1, -1):
        running = rewards[t] + gamma * running * (~ended[t]).to(rewards.dtype)
        out[t] = running
    return out


def advantages(returns: torch.Tensor, values: torch.Tensor) -> torch.Tensor:
    """A_t = R_t - V(s_t), detached: the actor does not push the critic."""
    return (returns - values).detach()


def entropy(logits: torch.Tensor) -> torch.Tensor:
    """H(pi) = -sum_a pi(a) log pi(a) for each row of logits."""
    log_p = F.log_softmax(logits, dim=-1)
    return -(log_p.exp() * log_p).sum(dim=-1)


def chosen_log_probs(logits: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """log pi(a_t | s_t) of the actions taken; ``logits`` (..., A), ``actions`` (...)."""
    return F.log_softmax(logits, dim=-1).gather(-1, actions.long().unsqueeze(-1)).squeeze(-1)


def actor_loss(logits: torch.Tensor, actions: torch.Tensor, advantage: torch.Tensor, beta: float) -> torch.Tensor:
    """-sum_t (log pi(a_t|s_t) A_t + beta H_t): policy gradient with an entropy bonus."""
    return -(chosen_log_probs(logits, actions) * advantage.detach() + beta * entropy(logits)).sum()


def critic_loss(values: torch.Tensor, returns: torch.Tensor) -> torch.Tensor:
    """1/2 sum_t (R_t - V(s_t))^2."""
    return 0.5 * (returns.detach() - values).pow(2).sum()
