"""The shared non-centred RMSProp of A3C: one running mean of squared gradients for all workers.

g = alpha g + (1 - alpha) grad^2 and theta -= lr grad / sqrt(g + eps), with eps inside the
square root as in the paper and async_deep_reinforce. ``g`` lives in shared memory, so
every worker's update both reads and refreshes the same statistics (Mnih et al. found
sharing them more robust than one per worker).
"""

from __future__ import annotations

from collections.abc import Iterable

import torch


class SharedRMSprop(torch.optim.Optimizer):
    """RMSProp whose squared-gradient averages are in shared memory; call ``share_memory()`` before starting workers."""

    def __init__(self, params: Iterable[torch.nn.Parameter], lr: float = 7e-4, alpha: float = 0.99, eps: float = 0.1):
        if lr < 0 or not 0.0 <= alpha < 1.0 or eps <= 0:
            raise ValueError(f"bad RMSProp settings lr={lr}, alpha={alpha}, eps={eps}")
        super().__init__(params, {"lr": lr, "alpha": alpha, "eps": eps})
        # the state exists from the start, so it can be moved to shared memory before any worker steps
        for group in self.param_groups:
            for p in group["params"]:
                self.state[p]["square_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)

    def share_memory(self) -> SharedRMSprop:
        for group in self.param_groups:
            for p in group["params"]:
                self.state[p]["square_avg"].share_memory_()
        return self

    def set_lr(self, lr: float) -> None:
        for group in self.param_groups:
            group["lr"] = lr

    @torch.no_grad()
    def step(self, closure=None):
        loss = closure() if closure is not None else None
        for group in self.param_groups:
            lr, alpha, eps = group["lr"], group["alpha"], group["eps"]
            for p in group["params"]:
                if p.grad is None:
                    continue
                g = self.state[p]["square_avg"]
                g.mul_(alpha).addcmul_(p.grad, p.grad, value=1.0 - alpha)
                p.addcdiv_(p.grad, (g + eps).sqrt_(), value=-lr)
        return loss
