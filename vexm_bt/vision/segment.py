"""Segmentation inside a box by Dirichlet process mixtures over active-feature pixels (paper eq. 2).

Observations: inside an object's box, the 25 pixels where the active features (the fused stride-4 map,
each channel scaled by its maximum over the frame, summed over channels, upsampled to the image)
are strongest; each gives RGB (0-1) and depth, 25 x 4 per box. One Dirichlet process mixture of
full-covariance Gaussians per class (scikit-learn's BayesianGaussianMixture with a
Dirichlet-process prior; components the process leaves empty are pruned) is fitted on about
100 boxes per class. Depth enters as the offset from the median depth of the box's 25 pixels:
an object's colour does not depend on how far away it is, its depth relief does not either.

At run time (eq. 2) the component of the box's class maximising weight x likelihood of the
box's 25 observations is chosen; its Gaussian gives every pixel of the box a probability
(exp(-d^2 / 2), d the Mahalanobis distance), and the pixels within its 99% ellipsoid, with a
depth reading, are the object's segmentation, projected on the depth map.
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from pathlib import Path

import numpy as np

from vexm_bt.errors import ModelFileError

TOP_PIXELS = 25
CHI2_4_99 = 13.277  # 99% quantile of chi-square with 4 degrees of freedom
REBUILD = "vexm train dpm"
FILE = "segmentation_dpm.npz"


def saliency(features: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """The active-feature strength per image pixel: (C, h, w) -> (H, W), each channel scaled to its frame maximum."""
    import cv2

    peak = features.reshape(features.shape[0], -1).max(1)
    z = (features / np.maximum(peak, 1e-6)[:, None, None]).sum(0).astype(np.float32)
    return cv2.resize(z, size, interpolation=cv2.INTER_LINEAR)


def box_slice(box, shape) -> tuple[slice, slice]:
    """The rows and columns of a box (x0, y0, x1, y1) in an image of ``shape``, clipped to it, one pixel at least."""
    h, w = shape
    x0, y0 = max(int(np.floor(box[0])), 0), max(int(np.floor(box[1])), 0)
    x1, y1 = min(int(np.ceil(box[2])), w), min(int(np.ceil(box[3])), h)
    return slice(y0, max(y1, y0 + 1)), slice(x0, max(x1, x0 + 1))


def observations(box, rgb: np.ndarray, depth: np.ndarray, sal: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The box's top-25 observations (n, 4): RGB and depth offset; and their median depth. None without depth readings."""
    rows, cols = box_slice(box, depth.shape)
    d = depth[rows, cols]
    valid = np.flatnonzero(np.isfinite(d.ravel()) & (d.ravel() > 0))
    if valid.size < 3:
        return None
    s = sal[rows, cols].ravel()[valid]
    top = valid[np.argsort(-s, kind="stable")[:TOP_PIXELS]]
    med = float(np.median(d.ravel()[top]))
    colour = rgb[rows, cols].reshape(-1, 3)[top].astype(np.float64) / 255.0
    return np.column_stack([colour, d.ravel()[top] - med]), med


@dataclasses.dataclass
class ClassMixture:
    """One class's Dirichlet process mixture: weights (K,), means (K, 4), precision Cholesky factors (K, 4, 4)."""

    weights: np.ndarray
    means: np.ndarray
    prec_chol: np.ndarray

    def mahalanobis2(self, x: np.ndarray, k: int) -> np.ndarray:
        y = (x - self.means[k]) @ self.prec_chol[k]
        return np.einsum("ij,ij->i", y, y)

    def log_lik(self, x: np.ndarray, k: int) -> np.ndarray:
        log_det = np.log(np.abs(np.diag(self.prec_chol[k]))).sum()
        return -0.5 * (self.mahalanobis2(x, k) + x.shape[1] * np.log(2 * np.pi)) + log_det

    def best_component(self, obs: np.ndarray) -> int:
        """Eq. 2: the component maximising p_k * f(Z | theta_k) for the box's observations."""
        scores = [np.log(w) + self.log_lik(obs, k).sum() for k, w in enumerate(self.weights)]
        return int(np.argmax(scores))


@dataclasses.dataclass
class Segment:
    """A box's segmentation: probability map and segmented depth (box-sized, 0 off the object), and the
    segmented pixels' image coordinates and depths (for back-projection)."""

    prob: np.ndarray
    depth_patch: np.ndarray
    us: np.ndarray
    vs: np.ndarray
    depth: np.ndarray


class Segmenter:
    """The per-class mixtures, loaded from ``segmentation_dpm.npz``."""

    def __init__(self, mixtures: dict[str, ClassMixture]):
        self.mixtures = mixtures

    @classmethod
    def load(cls, path: Path) -> Segmenter:
        path = Path(path)
        if not path.is_file():
            raise ModelFileError("segmentation mixtures not found", source=str(path), fix=f"rebuild them with: {REBUILD}")
        try:
            with np.load(path, allow_pickle=False) as data:
                names = json.loads(str(data["classes"]))
                mixtures = {n: ClassMixture(data[f"{n}/weights"], data[f"{n}/means"], data[f"{n}/prec_chol"]) for n in names}
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            raise ModelFileError(f"unreadable segmentation mixtures ({type(exc).__name__}: {exc})", source=str(path),
                                 fix=f"rebuild them with: {REBUILD}") from None
        for name, m in mixtures.items():
            k = len(m.weights)
            if k == 0 or m.means.shape != (k, 4) or m.prec_chol.shape != (k, 4, 4):
                raise ModelFileError(f"the mixture of '{name}' has the wrong shape", source=str(path), fix=f"rebuild it with: {REBUILD}")
        return cls(mixtures)

    def save(self, path: Path) -> None:
        arrays = {"classes": np.array(json.dumps(sorted(self.mixtures)))}
        for n, m in self.mixtures.items():
            arrays.update({f"{n}/weights": m.weights, f"{n}/means": m.means, f"{n}/prec_chol": m.prec_chol})
        np.savez(path, **arrays)

    def segment(self, cls: str, box, rgb: np.ndarray, depth: np.ndarray, sal: np.ndarray) -> Segment:
        """The segmentation of a box of class ``cls`` (eq. 2); classes without a mixture keep every depth pixel near the box's."""
        rows, cols = box_slice(box, depth.shape)
        d = depth[rows, cols]
        valid = np.isfinite(d) & (d > 0)
        obs = observations(box, rgb, depth, sal)
        mixture = self.mixtures.get(cls)
        if obs is None:
            prob = np.zeros(d.shape)
        elif mixture is None:
            prob = (np.abs(d - obs[1]) < 0.3).astype(float)
        else:
            k = mixture.best_component(obs[0])
            colour = rgb[rows, cols].reshape(-1, 3).astype(np.float64) / 255.0
            x = np.column_stack([colour, (d - obs[1]).ravel()])
            m2 = mixture.mahalanobis2(np.nan_to_num(x), k).reshape(d.shape)
            prob = np.exp(-0.5 * np.minimum(m2, 60.0))
            prob[m2 > CHI2_4_99] = 0.0
        mask = valid & (prob > 0)
        vs, us = np.nonzero(mask)
        return Segment(prob * valid, np.where(mask, d, 0.0), us + cols.start, vs + rows.start, d[mask])


def fit_mixture(obs: np.ndarray, seed: int, max_components: int = 8) -> ClassMixture:
    """A Dirichlet process mixture fitted to (n, 4) observations; components with almost no weight are dropped."""
    from sklearn.mixture import BayesianGaussianMixture

    gm = BayesianGaussianMixture(n_components=max_components, covariance_type="full",
                                 weight_concentration_prior_type="dirichlet_process", weight_concentration_prior=1.0,
                                 reg_covar=1e-4, max_iter=300, random_state=seed).fit(obs)
    keep = gm.weights_ > 1e-2
    w = gm.weights_[keep]
    return ClassMixture(w / w.sum(), gm.means_[keep], gm.precisions_cholesky_[keep])
