"""The conformance suite every registered descriptor and distance metric must pass unchanged.

Parametrised over :data:`qapcorr.shapes.descriptors.DESCRIPTORS` and
:data:`qapcorr.shapes.distances.METRICS`, on the bundled wolf mesh (unit area), so a newly
registered entry is tested with no edit here.

Descriptors: ``(n_points, dim)`` and finite, deterministic, pointwise (a row depends on its
point only), honour ``n_eigs(k)`` (it is enough, and at least the constant plus ``k``), and
``signed`` tells the truth: a signed descriptor changes when an eigenfunction's sign flips (and
the matching ``signs`` entry undoes it), an unsigned one does not.

Metrics: ``(n, n)``, finite, symmetric, zero diagonal, nonnegative, and relabelling the samples
permutes the matrix; a metric with a ``scale_degree`` scales by ``s ** scale_degree`` with the
mesh. A metric whose optional modules are missing (``METRICS.is_available``) is skipped.
"""

from __future__ import annotations

import numpy as np
import pytest

from qapcorr.data import HERE as DATA
from qapcorr.shapes import load_mesh, normalize_scale, spectrum
from qapcorr.shapes.descriptors import DESCRIPTORS
from qapcorr.shapes.distances import METRICS

K = 4  # descriptor size: small, so the eig/abs checks are about the contract, not the cost
N_POINTS = 200
N_SAMPLES = 8
#: eigenpairs of the shared spectrum: the most any registered descriptor asks for at K, and
#: the spectral metrics' 51 (qapcorr.correspondence.pipeline.SPECTRAL_METRIC_EIGS)
N_EIGS = max([51, *(d.n_eigs(K) for d in DESCRIPTORS.values())])


@pytest.fixture(scope="module")
def wolf():
    mesh, _ = normalize_scale(load_mesh(DATA / "wolf0.off"), "area")
    return mesh


@pytest.fixture(scope="module")
def wolf_spectrum(wolf):
    return spectrum(wolf, N_EIGS, seed=0)


@pytest.fixture(scope="module")
def points(wolf):
    return np.random.default_rng(0).choice(wolf.n_vertices, N_POINTS, replace=False)


# ============================================================================ descriptors
class TestDescriptorConformance:
    @pytest.fixture(params=DESCRIPTORS.names())
    def desc(self, request):
        return DESCRIPTORS.get(request.param)

    @staticmethod
    def _pairs(spec, desc, rows=None):
        ne = desc.n_eigs(K)
        evecs = spec.evecs[:, :ne] if rows is None else spec.evecs[rows, :ne]
        return spec.evals[:ne], evecs

    def test_shape_finite_deterministic(self, desc, wolf_spectrum, points):
        evals, evecs = self._pairs(wolf_spectrum, desc, points)
        F = desc(evals, evecs, K)
        assert F.ndim == 2 and F.shape[0] == N_POINTS and F.shape[1] >= 1
        assert np.all(np.isfinite(F))
        np.testing.assert_array_equal(desc(evals, evecs, K), F)
        if desc.name in ("eig", "abs"):
            assert F.shape[1] == K  # one column per eigenfunction

    def test_pointwise(self, desc, wolf_spectrum, points):
        # the pipeline describes X's samples and all of Y's vertices with separate calls
        evals, evecs = self._pairs(wolf_spectrum, desc)
        np.testing.assert_allclose(desc(evals, evecs[points], K), desc(evals, evecs, K)[points],
                                   rtol=1e-12, atol=1e-15)

    def test_n_eigs_is_enough(self, desc, wolf_spectrum, points):
        ne = desc.n_eigs(K)
        assert isinstance(ne, int) and K + 1 <= ne <= N_EIGS
        assert desc.n_eigs(K + 1) >= ne  # more descriptors never need fewer eigenpairs
        # given exactly n_eigs(k) pairs it runs, with the same width as the pipeline's call
        evals, evecs = self._pairs(wolf_spectrum, desc, points)
        assert desc(evals, evecs, K).shape[0] == N_POINTS

    def test_signed_flag(self, desc, wolf_spectrum, points):
        evals, evecs = self._pairs(wolf_spectrum, desc, points)
        F = desc(evals, evecs, K)
        flipped = evecs.copy()
        flipped[:, 1] *= -1  # the first non-constant eigenfunction, used by every descriptor
        G = desc(evals, flipped, K)
        if desc.signed:
            assert not np.allclose(G, F), f"{desc.name} is signed but ignores a sign flip"
            signs = np.ones(K)
            signs[0] = -1  # the flip, undone by the sign sequence
            np.testing.assert_allclose(desc(evals, flipped, K, signs), F, rtol=1e-12)
        else:
            np.testing.assert_allclose(G, F, rtol=1e-12, atol=1e-15)
            signs = -np.ones(K)
            np.testing.assert_allclose(desc(evals, evecs, K, signs), F, rtol=1e-12, atol=1e-15)


# ============================================================================ metrics
@pytest.fixture(scope="module")
def samples(points):
    """The metric suite's sample vertices."""
    return points[:N_SAMPLES]


class TestMetricConformance:
    @pytest.fixture(params=METRICS.names())
    def metric(self, request):
        if not METRICS.is_available(request.param):
            entry = METRICS.get(request.param)
            pytest.skip(f"metric {request.param!r} needs {', '.join(entry.requires)}, "
                        "not installed here")
        return METRICS.get(request.param)

    def test_distance_matrix(self, metric, wolf, wolf_spectrum, samples):
        D = metric(wolf, wolf_spectrum, samples)
        n = samples.size
        assert D.shape == (n, n)
        assert np.all(np.isfinite(D))
        np.testing.assert_allclose(D, D.T, rtol=1e-10, atol=1e-12)
        assert np.all(np.diag(D) == 0)
        assert np.all(D >= 0) and np.all(D[~np.eye(n, dtype=bool)] > 0)  # distinct points

    def test_relabelling_samples_permutes_matrix(self, metric, wolf, wolf_spectrum, samples):
        perm = np.random.default_rng(1).permutation(samples.size)
        D = metric(wolf, wolf_spectrum, samples)
        np.testing.assert_allclose(metric(wolf, wolf_spectrum, samples[perm]),
                                   D[np.ix_(perm, perm)], rtol=1e-9, atol=1e-12)

    def test_get_metric_is_the_function(self, metric, wolf, wolf_spectrum, samples):
        from qapcorr.shapes.distances import get_metric

        assert get_metric(metric.name) is metric.func

    def test_scale_behaviour(self, metric, wolf, wolf_spectrum, samples):
        s = 2.0
        big = wolf.scaled(s)
        big_spec = spectrum(big, N_EIGS, seed=0) if metric.spectral else wolf_spectrum
        D_big, D = metric(big, big_spec, samples), metric(wolf, wolf_spectrum, samples)
        if metric.scale_degree is not None:
            np.testing.assert_allclose(D_big, s ** metric.scale_degree * D, rtol=1e-5,
                                       atol=1e-9)
            return
        # "no scale law" is a claim too: no single factor maps D onto D of the scaled mesh
        off = ~np.eye(len(samples), dtype=bool)
        ratio = D_big[off] / D[off]
        assert np.all(np.isfinite(ratio)) and ratio.std() > 1e-3 * abs(ratio.mean())


def test_spectral_metrics_are_the_flagged_entries():
    from qapcorr.shapes.distances import SPECTRAL_METRICS

    assert set(SPECTRAL_METRICS) == {n for n, m in METRICS.items() if m.spectral}
    assert {"commute", "diffusion"} <= SPECTRAL_METRICS and "heat" not in SPECTRAL_METRICS
