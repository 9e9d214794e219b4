"""Eigenfunction sign sequences and intrinsic symmetries (paper Sec. 5.3).

Each Laplace--Beltrami eigenfunction is defined only up to sign, so the descriptors of two
shapes can be compared only after the signs are aligned. A bilaterally symmetric shape has two
sign sequences that both align well -- the direct one and the mirrored one, which differs in the
*antisymmetric* eigenfunctions -- and the paper finds both:

1. **Coarse map** (Eq. 27): each of ``N₁`` farthest-point samples of X is paired with the sample
   of Y nearest in the sign-free descriptor ``|φ|``. These pairs mix the direct and the mirrored
   map, plus errors.
2. **Distortion** (Eq. 28): ``A[m, n] = |d_X(x_m, x_n) - d_Y(y_m, y_n)|`` between coarse pairs;
   pairs that belong to the same near-isometry have small mutual distortion.
3. **Clusters**: classical MDS of ``A`` and k-means (scikit-learn, seeded) into ``J`` clusters of
   mutually consistent pairs.
4. **Signs per cluster** (Eq. 29): ``s_i = argmin_{s=±1} Σ_m |φ_i^X(x_m) - s φ_i^Y(y_m)|``.
5. **Vote**: identical sign sequences are pooled; the support of a sequence is the number of
   clusters that produced it. The paper keeps the best supported sequences (``rank="vote"``).
6. **Consistency check** (our addition, the default ``rank="consistency"``): every candidate
   sequence is scored by the metric distortion of the coarse map it induces in the *signed*
   descriptor (:func:`coarse_distortion`), and the sequences within a tolerance of the best are
   kept. See :func:`estimate_sign_sequences` for why the vote alone is not enough on the less
   isometric TOSCA classes.

Clusters whose pairs lie where an eigenfunction nearly vanishes decide its sign by noise; such
clusters are expected to scatter over many sequences while the consistent ones agree, which is
why the vote works. A cluster's vote is dropped when, for some eigenfunction, the two signs fit
about equally well (``min_margin``): it carries no information about that eigenfunction.

Near-repeated eigenvalues
-------------------------
When two eigenvalues nearly coincide the eigenfunctions may *rotate* into each other or swap
order between the shapes, which no sign sequence represents. :func:`near_degenerate_pairs` reports
such pairs (relative gap below 1 %), and :func:`estimate_sign_sequences` records them in its
result, so callers can warn or choose a different ``k``; the method itself only handles flips,
as in the paper. On the TOSCA classes used here the first six eigenfunctions flip but do not mix.

The orientation test that tells the direct sign sequence from the mirrored one is in
:mod:`qapcorr.correspondence.orientation`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from scipy.spatial import cKDTree
from threadpoolctl import threadpool_limits

__all__ = [
    "SignSequence",
    "SignEstimate",
    "coarse_map",
    "distortion_matrix",
    "classical_mds",
    "cluster_pairs",
    "cluster_signs",
    "vote",
    "coarse_distortion",
    "coarse_distortions",
    "estimate_sign_sequences",
    "near_degenerate_pairs",
]


@dataclass(frozen=True)
class SignSequence:
    """A voted sign sequence.

    Attributes
    ----------
    signs : tuple of int
        ``+1``/``-1`` for each of the ``k`` eigenfunctions (multiply Y's eigenfunctions by them).
    support : int
        Number of clusters that voted for it.
    fraction : float
        ``support`` over the number of clusters that voted at all.
    distortion : float
        Global consistency of the sequence (:func:`coarse_distortion`; lower is better, ``nan``
        when not evaluated).
    """

    signs: tuple[int, ...]
    support: int
    fraction: float
    distortion: float = float("nan")


@dataclass(frozen=True, eq=False)
class SignEstimate:
    """Everything the sign estimation found.

    Attributes
    ----------
    sequences : list of SignSequence
        The kept sequences, best first (by ``rank``).
    votes : list of SignSequence
        Every sequence any cluster voted for, best supported first.
    candidates : list of SignSequence
        Every sequence whose global distortion was evaluated, most consistent first.
    coarse : ndarray of int64, shape (N₁,)
        The coarse map: ``coarse[m]`` is the Y coarse sample paired with X coarse sample ``m``.
    labels : ndarray of int64, shape (N₁,)
        Cluster of each coarse pair.
    cluster_signs : ndarray, shape (J, k)
        The sign sequence each cluster chose (0 marks a cluster that abstained).
    near_degenerate : list of tuple
        Index pairs ``(i, i+1)`` (1-based eigenfunction numbers) with nearly equal eigenvalues.
    perm : tuple of int or None
        The order of Y's eigenfunctions the sequences refer to (``φ_Y[:, perm]``), set by
        :func:`~qapcorr.correspondence.switching.estimate_with_switching`; None: as computed.
    perm_distortions : dict
        Best coarse distortion of every order tried (empty without switching).
    perm_signs : dict
        The most consistent sign sequence of every order tried (empty without switching).
    """

    sequences: list[SignSequence]
    votes: list[SignSequence]
    candidates: list[SignSequence]
    coarse: np.ndarray
    labels: np.ndarray
    cluster_signs: np.ndarray
    near_degenerate: list[tuple[int, int]] = field(default_factory=list)
    perm: tuple[int, ...] | None = None
    perm_distortions: dict = field(default_factory=dict)
    perm_signs: dict = field(default_factory=dict)


# ----------------------------------------------------------------------------- stages
def coarse_map(FX, FY) -> np.ndarray:
    """Eq. 27: for each row of ``FX`` the index of the nearest row of ``FY`` (L2)."""
    FX, FY = np.asarray(FX, dtype=np.float64), np.asarray(FY, dtype=np.float64)
    if FX.ndim != 2 or FY.ndim != 2 or FX.shape[1] != FY.shape[1]:
        raise ValueError(f"descriptor arrays must be (n, d) with equal d, got {FX.shape} "
                         f"and {FY.shape}")
    return cKDTree(FY).query(FX)[1].astype(np.int64)


def distortion_matrix(DX, DY, corr) -> np.ndarray:
    """Eq. 28: ``A[m, n] = |DX[m, n] - DY[corr[m], corr[n]]|`` for the pairs ``(m, corr[m])``."""
    DX, DY = np.asarray(DX, dtype=np.float64), np.asarray(DY, dtype=np.float64)
    corr = np.asarray(corr, dtype=np.int64)
    if DX.shape != (corr.size, corr.size):
        raise ValueError(f"DX must be ({corr.size}, {corr.size}), got {DX.shape}")
    return np.abs(DX - DY[np.ix_(corr, corr)])


def classical_mds(A, n_components: int = 8) -> np.ndarray:
    """Classical (Torgerson) MDS of a dissimilarity matrix: coordinates ``(n, n_components)``.

    ``A`` need not be Euclidean; negative eigenvalues of the double-centred Gram matrix are
    dropped.
    """
    A = np.asarray(A, dtype=np.float64)
    A2 = (0.5 * (A + A.T)) ** 2
    n = A2.shape[0]
    c = min(int(n_components), n)
    # Double centring without forming J: B = -1/2 (A² - row means - column means + mean).
    r = A2.mean(axis=1)
    B = -0.5 * (A2 - r[:, None] - r[None, :] + r.mean())
    # Only the top c eigenpairs are needed: the subset driver is several times faster. One BLAS
    # thread: a 1000 x 1000 tridiagonalisation gains nothing from a second one, and when another
    # process holds a core the threads spin against it (benchmarks/README.md, robustness).
    with threadpool_limits(limits=1, user_api="blas"):
        w, U = scipy.linalg.eigh(B, subset_by_index=[n - c, n - 1], driver="evr")
    order = np.argsort(w)[::-1]
    w, U = np.maximum(w[order], 0.0), U[:, order]
    return U * np.sqrt(w)


def cluster_pairs(A, n_clusters: int = 50, *, n_components: int = 8, seed: int = 0
                  ) -> np.ndarray:
    """Classical MDS of ``A`` then k-means: a cluster label for each coarse pair."""
    from sklearn.cluster import KMeans

    Z = classical_mds(A, n_components)
    n_clusters = min(int(n_clusters), Z.shape[0])
    km = KMeans(n_clusters=n_clusters, n_init=4, random_state=seed)
    # One thread (OpenMP and BLAS): 1000 points in 8 dimensions are too few to share, and a
    # second thread spins against any other process on the cores (the same labels either way).
    with threadpool_limits(limits=1):
        return km.fit_predict(Z).astype(np.int64)


def cluster_signs(PX, PY, labels, n_clusters: int | None = None, *, min_margin: float = 0.1
                  ) -> np.ndarray:
    """Eq. 29 for every cluster: the sign of each eigenfunction that best aligns the pairs.

    Parameters
    ----------
    PX, PY : ndarray, shape (N, k)
        Eigenfunction values at the two points of each coarse pair (row m: pair m).
    labels : ndarray of int, shape (N,)
    n_clusters : int, optional
        Number of clusters (default ``labels.max() + 1``).
    min_margin : float
        A cluster abstains (row of zeros) when for some eigenfunction
        ``|cost(+1) - cost(-1)| < min_margin · (cost(+1) + cost(-1))``: both signs fit about as
        well, so the cluster carries no information about that eigenfunction.

    Returns
    -------
    ndarray of int, shape (J, k)
        ``+1``/``-1`` per eigenfunction, or all zeros for an abstaining or empty cluster.
    """
    PX, PY = np.asarray(PX, dtype=np.float64), np.asarray(PY, dtype=np.float64)
    labels = np.asarray(labels, dtype=np.int64)
    J = int(labels.max()) + 1 if n_clusters is None else int(n_clusters)
    out = np.zeros((J, PX.shape[1]), dtype=np.int64)
    for c in range(J):
        m = labels == c
        if not m.any():
            continue
        plus = np.abs(PX[m] - PY[m]).sum(axis=0)
        minus = np.abs(PX[m] + PY[m]).sum(axis=0)
        if np.any(np.abs(plus - minus) < min_margin * (plus + minus)):
            continue
        out[c] = np.where(plus <= minus, 1, -1)
    return out


def vote(signs: np.ndarray) -> list[SignSequence]:
    """Pool identical per-cluster sign sequences (abstentions dropped), best supported first."""
    signs = np.asarray(signs, dtype=np.int64)
    voting = signs[np.abs(signs).min(axis=1) == 1] if signs.size else signs
    if voting.shape[0] == 0:
        return []
    uniq, counts = np.unique(voting, axis=0, return_counts=True)
    order = np.lexsort((-uniq[:, 0], -counts))  # ties: stable, +1 first
    total = int(counts.sum())
    return [SignSequence(tuple(int(s) for s in uniq[i]), int(counts[i]), counts[i] / total)
            for i in order]


def near_degenerate_pairs(evals_x, evals_y, k: int, rel_gap: float = 0.01
                          ) -> list[tuple[int, int]]:
    """Consecutive non-constant eigenfunctions ``(i, i+1)`` (1-based) whose eigenvalues differ by
    less than ``rel_gap`` (relative) on either shape."""
    out = []
    for ev in (np.asarray(evals_x), np.asarray(evals_y)):
        lam = ev[1:k + 1]
        for i in range(len(lam) - 1):
            if abs(lam[i + 1] - lam[i]) < rel_gap * abs(lam[i + 1]) and (i + 1, i + 2) not in out:
                out.append((i + 1, i + 2))
    return sorted(out)


def coarse_distortion(PX, PY, DX, DY, signs) -> float:
    """Global consistency of a sign sequence on the coarse samples.

    The coarse samples of X are paired with their nearest neighbours in the *signed* descriptor
    ``(φ^X)`` vs ``(s ∘ φ^Y)``, and the mean metric distortion of that map,
    ``mean_mn |DX[m, n] - DY[c_m, c_n]|``, is returned relative to ``mean(DX)``. A correct sign
    sequence (the direct or the mirrored one) pairs points consistently all over the shape; a
    wrong flip of one eigenfunction sends part of the shape to the wrong place and raises it.
    """
    return coarse_distortions(PX, PY, DX, DY, [signs])[0]


def coarse_distortions(PX, PY, DX, DY, sequences) -> list[float]:
    """:func:`coarse_distortion` of each sign sequence, sharing the work between them.

    ``|φ^X - s φ^Y| = |s φ^X - φ^Y|`` exactly (a sign flip is exact in floating point), so one
    k-d tree on ``φ^Y`` answers every sequence's nearest neighbours (queried with ``s φ^X``);
    ``mean(DX)`` is computed once. The values are :func:`coarse_distortion`'s bit for bit (up
    to which of two exactly equidistant neighbours is taken).
    """
    PX, PY = np.asarray(PX, dtype=np.float64), np.asarray(PY, dtype=np.float64)
    if PX.ndim != 2 or PY.ndim != 2 or PX.shape[1] != PY.shape[1]:
        raise ValueError(f"descriptor arrays must be (n, d) with equal d, got {PX.shape} "
                         f"and {PY.shape}")
    DX, DY = np.asarray(DX), np.asarray(DY)
    tree, mean_x = cKDTree(PY), DX.mean()
    out = []
    for signs in sequences:
        c = tree.query(PX * np.asarray(signs, dtype=np.float64))[1]
        gap = DY.take(c, axis=0).take(c, axis=1)  # DY[c][:, c]; take is the faster gather
        np.subtract(DX, gap, out=gap)
        out.append(float(np.abs(gap, out=gap).mean() / mean_x))
    return out


def _candidates(votes: list[SignSequence], k: int, max_enumerate: int) -> list[tuple[int, ...]]:
    """All 2^k sequences when ``k <= max_enumerate``; else the voted ones and their single flips."""
    if k <= max_enumerate:
        grid = np.array(np.meshgrid(*[[1, -1]] * k, indexing="ij")).reshape(k, -1).T
        return [tuple(int(v) for v in row) for row in grid]
    out: dict[tuple[int, ...], None] = {}
    for v in votes:
        out[v.signs] = None
        for i in range(k):
            f = list(v.signs)
            f[i] = -f[i]
            out[tuple(f)] = None
    return list(out)


def estimate_sign_sequences(PX, PY, DX, DY, *, n_clusters: int = 50, n_sequences: int | None = None,
                            rank: str = "consistency", tolerance: float = 0.05,
                            min_fraction: float = 0.25, n_components: int = 8, seed: int = 0,
                            min_margin: float = 0.1, max_enumerate: int = 8,
                            evals=None) -> SignEstimate:
    """The whole Sec. 5.3 procedure on coarse samples, with a global consistency check.

    Parameters
    ----------
    PX, PY : ndarray, shape (N₁, k) and (N₁', k)
        The ``k`` non-constant eigenfunctions at the coarse samples of X and Y.
    DX, DY : ndarray, shape (N₁, N₁) and (N₁', N₁')
        Geodesic distances between the coarse samples (same normalisation on both shapes).
    n_clusters : int
        ``J`` (paper: 50).
    n_sequences : int, optional
        Keep this many sequences. When None the rule depends on ``rank``.
    rank : {"consistency", "vote"}
        ``"vote"`` is the paper's rule: sequences ordered by cluster support, and with
        ``n_sequences=None`` every one with at least ``min_fraction`` of the best support (and
        2 clusters). ``"consistency"`` (default) orders the candidates (every sequence when
        ``k <= max_enumerate``, else the voted ones and their single flips) by
        :func:`coarse_distortion`, and with ``n_sequences=None`` keeps those within
        ``tolerance`` (relative) of the best. The vote is still computed and reported as
        ``support``.
    tolerance : float
        Automatic rule of ``rank="consistency"``.
    min_fraction : float
        Automatic rule of ``rank="vote"``.
    n_components : int
        MDS dimension.
    seed : int
        k-means seed.
    min_margin : float
        Abstention threshold of :func:`cluster_signs`.
    max_enumerate : int
        Largest ``k`` for which all ``2^k`` sequences are checked.
    evals : tuple of ndarray, optional
        ``(evals_x, evals_y)`` (constant first), to report near-degenerate eigenvalue pairs.

    Returns
    -------
    SignEstimate

    Notes
    -----
    Why the check: the clusters of step 3 are small and spatially compact, and where two poses
    are only roughly isometric (TOSCA centaur, cat) an eigenfunction that is small and flat in
    a region may have opposite signs there on the two shapes. Such clusters vote consistently
    for a wrong flip: on centaur0--centaur1 the direct sequence gets 2 of 50 votes while two
    one-flip-wrong sequences get 8 each. The global distortion of the signed coarse map
    separates the direct and mirrored sequences from all others on every TOSCA pair tried.
    """
    PX, PY = np.asarray(PX, dtype=np.float64), np.asarray(PY, dtype=np.float64)
    if PX.shape[1] != PY.shape[1]:
        raise ValueError(f"PX and PY must have the same number of eigenfunctions, got "
                         f"{PX.shape[1]} and {PY.shape[1]}")
    if n_sequences is not None and (isinstance(n_sequences, bool) or int(n_sequences) < 1):
        raise ValueError(f"n_sequences must be a positive integer, got {n_sequences!r}")
    if rank not in ("consistency", "vote"):
        raise ValueError(f"rank must be 'consistency' or 'vote', got {rank!r}")
    DX, DY = np.asarray(DX, dtype=np.float64), np.asarray(DY, dtype=np.float64)
    k = PX.shape[1]
    corr = coarse_map(np.abs(PX), np.abs(PY))
    A = distortion_matrix(DX, DY, corr)
    labels = cluster_pairs(A, n_clusters, n_components=n_components, seed=seed)
    cs = cluster_signs(PX, PY[corr], labels, n_clusters, min_margin=min_margin)
    votes = vote(cs)
    if not votes:
        # Every cluster abstained: fall back to the plain per-eigenfunction vote over all pairs.
        votes = vote(cluster_signs(PX, PY[corr], np.zeros(len(corr), dtype=np.int64), 1,
                                   min_margin=0.0))
    support = {v.signs: v for v in votes}
    total = sum(v.support for v in votes)
    candidates = []
    sequences = _candidates(votes, k, max_enumerate)
    for sig, dis in zip(sequences, coarse_distortions(PX, PY, DX, DY, sequences), strict=True):
        v = support.get(sig)
        sup = v.support if v else 0
        candidates.append(SignSequence(sig, sup, sup / total if total else 0.0, dis))
    candidates.sort(key=lambda q: (q.distortion, -q.support))
    if rank == "vote":
        ordered = [next(c for c in candidates if c.signs == v.signs) for v in votes]
        if n_sequences is not None:
            kept = ordered[: int(n_sequences)]
        else:
            top = ordered[0].support
            kept = [v for v in ordered if v.support >= max(min_fraction * top, 2)] or ordered[:1]
    else:
        if n_sequences is not None:
            kept = candidates[: int(n_sequences)]
        else:
            best = candidates[0].distortion
            kept = [c for c in candidates if c.distortion <= best * (1 + tolerance)]
    nd = near_degenerate_pairs(*evals, k) if evals is not None else []
    return SignEstimate(kept, votes, candidates, corr, labels, cs, nd)
