"""Seeded synthetic instances with a known ground truth, for tests, benchmarks and notebooks.

:func:`shape_like_instance` imitates the paper's setting without meshes: Y is ``n_y`` points on
an ellipsoid, X is ``n_x`` of them moved by a small nonrigid perturbation, the metric is the
chord distance, and the descriptors are a few smooth functions of position plus noise (good
descriptors, so the LP relaxation is usually tight -- the regime of the paper's Table 1).
"""

from __future__ import annotations

import numpy as np

from .problem import QAPProblem

__all__ = ["shape_like_instance", "distance_matrix"]


def distance_matrix(Z: np.ndarray) -> np.ndarray:
    """Euclidean distances between the rows of ``Z``."""
    diff = Z[:, None, :] - Z[None, :, :]
    return np.sqrt((diff * diff).sum(axis=-1))


def _ellipsoid_points(n: int, rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v * np.array([1.0, 0.8, 0.6])


def _descriptors(P: np.ndarray, k: int) -> np.ndarray:
    x, y, z = P.T
    feats = [x, y, z, x * y, y * z, z * x, x * x - y * y, np.sin(2 * x), np.cos(2 * y), z * z]
    return np.stack(feats[:k], axis=1)


def shape_like_instance(n_x: int, n_y: int, *, seed: int = 0, lam: float = 0.3,
                        deform: float = 0.03, descriptor_noise: float = 0.05, k: int = 6,
                        constraints: str = "many-to-one", loss: str = "l1",
                        linear: bool = True) -> tuple[QAPProblem, np.ndarray]:
    """A many-to-one metric-distortion instance and its ground-truth assignment.

    Parameters
    ----------
    n_x, n_y : int
        Points of X and Y (``n_x <= n_y``); X's points are perturbed copies of Y's.
    deform : float
        Size of the nonrigid perturbation of X (relative to the shape's size).
    descriptor_noise : float
        Noise added to the descriptors of X.
    linear : bool
        False gives ``b = 0`` (the ablation's "Dis_q only", the hard case for the LP bound).

    Returns
    -------
    problem : QAPProblem
        Normalised as in the paper.
    truth : ndarray
        For each x, the index of the y it was made from.
    """
    if not 1 <= n_x <= n_y:
        raise ValueError(f"need 1 <= n_x <= n_y, got n_x={n_x}, n_y={n_y}")
    rng = np.random.default_rng(seed)
    Y = _ellipsoid_points(n_y, rng)
    truth = rng.choice(n_y, size=n_x, replace=False)
    X = Y[truth] + deform * np.sin(3.0 * Y[truth][:, ::-1]) + 0.2 * deform * rng.normal(
        size=(n_x, 3))
    fx = _descriptors(X, k) + descriptor_noise * rng.normal(size=(n_x, k))
    fy = _descriptors(Y, k)
    b = distance_matrix(np.vstack([fx, fy]))[:n_x, n_x:] if linear else np.zeros((n_x, n_y))
    prob = QAPProblem.from_metric(distance_matrix(X), distance_matrix(Y), b, lam=lam, loss=loss,
                                  constraints=constraints, normalize=True,
                                  name=f"synthetic-{n_x}x{n_y}-s{seed}")
    return prob, truth
