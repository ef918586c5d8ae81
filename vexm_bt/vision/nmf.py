"""Bayesian NMF whose rank is chosen by automatic relevance determination (Tan & Fevotte, 2013).

V (F x N, non-negative) ~ W H with W (F x K), H (K x N). Column k of W and row k of H share a
relevance lambda_k with exponential (L1) priors w_fk, h_kn ~ Exp(1 / lambda_k) and an inverse-gamma
prior IG(a, b) on lambda_k. The MAP estimate under the KL divergence (beta = 1, dispersion phi = 1)
is reached by the paper's majorisation-minimisation updates

    H <- H * (W^T (V / WH)) / (W^T 1 + phi / lambda)
    W <- W * ((V / WH) H^T) / (1 H^T + phi / lambda)
    lambda_k <- (sum_f w_fk + sum_n h_kn + b) / (F + N + a + 1)

Components whose relevance falls to its floor b / (F + N + a + 1) carry nothing: the number of
the others is the effective rank. b follows the paper's rule of thumb from the data's mean.
Written from the paper's equations (the public implementations are GPL).
"""

from __future__ import annotations

import dataclasses

import numpy as np

EPS = 1e-12


@dataclasses.dataclass
class NMFResult:
    W: np.ndarray
    H: np.ndarray
    relevance: np.ndarray
    rank: int  # components above the relevance floor
    iterations: int

    def reconstruction(self) -> np.ndarray:
        return self.W @ self.H


def ard_nmf(V: np.ndarray, max_rank: int | None = None, a: float = 5.0, tol: float = 1e-6, max_iter: int = 5000,
            prune_tol: float = 1e-3, seed: int = 0) -> NMFResult:
    """Factorise ``V`` with ARD over at most ``max_rank`` components (default min(F, N))."""
    V = np.asarray(V, dtype=float)
    if V.ndim != 2 or (V < 0).any():
        raise ValueError("V must be a non-negative matrix")
    F, N = V.shape
    K = max_rank or min(F, N)
    rng = np.random.default_rng(seed)
    mean = max(float(V.mean()), EPS)
    W = rng.uniform(0.1, 1.0, (F, K)) * np.sqrt(mean / K)
    H = rng.uniform(0.1, 1.0, (K, N)) * np.sqrt(mean / K)
    c = F + N + a + 1
    b = np.sqrt((a - 1) * (a - 2) * mean / K)  # Tan & Fevotte's choice for the L1 prior
    lam = (W.sum(0) + H.sum(1) + b) / c
    phi = 1.0
    previous = np.inf
    it = 0
    for it in range(1, max_iter + 1):
        WH = W @ H + EPS
        H *= (W.T @ (V / WH)) / (W.sum(0)[:, None] + phi / lam[:, None])
        WH = W @ H + EPS
        W *= ((V / WH) @ H.T) / (H.sum(1)[None, :] + phi / lam[None, :])
        lam = (W.sum(0) + H.sum(1) + b) / c
        if it % 20 == 0:
            WH = W @ H + EPS
            kl = float(np.sum(np.where(V > 0, V * np.log((V + EPS) / WH), 0.0) - V + WH))
            objective = kl + float(np.sum((W.sum(0) + H.sum(1) + b) / lam + c * np.log(lam)))
            if abs(previous - objective) <= tol * max(abs(objective), 1.0):
                break
            previous = objective
    floor = b / c
    rank = int(np.sum((lam - floor) / floor > prune_tol))
    return NMFResult(W, H, lam, rank, it)
