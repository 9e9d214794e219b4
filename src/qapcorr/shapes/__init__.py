"""Shape stages of the pipeline, each a plain function from arrays to arrays.

=================  ==========================================================
module             stage
=================  ==========================================================
``mesh``           load, validate, file ids
``intake``         repairs on load (duplicates, degenerate faces, winding, components)
``spikes``         outlier vertices far off the surface, found and moved back (``despike``)
``scale``          scale normalisation (unit area or geodesic diameter)
``spectral``       Laplace--Beltrami operator and eigenpairs
``descriptors``    pointwise descriptors (eigenfunctions, ``|φ|``, HKS, WKS), ``d_F``
``distances``      geodesic / spectral distances between samples
``sampling``       farthest-point sampling in geodesic distance
``prepare``        stages 1--3 of one shape (or a pair, in two processes): ``ShapeData``
``cache``          the on-disk cache of ``prepare`` (``cache_dir``, ``cache_info``, ...) and
                   of ``prepare.cached_spectrum``
=================  ==========================================================

Sign sequences, symmetry and orientation are pair-level stages: :mod:`qapcorr.correspondence`.
"""

from .cache import cache_dir, cache_info, clear_cache
from .descriptors import DESCRIPTORS, descriptor_distance, get_descriptor
from .distances import METRICS, HeatGeodesics, get_metric
from .intake import MeshReport
from .mesh import Mesh, load_mesh, make_mesh, validate_mesh
from .prepare import ShapeData, prepare_shape, prepare_shapes
from .sampling import FPSResult, farthest_point_sampling, fps
from .scale import normalize_scale
from .spectral import Spectrum, eigenpairs, laplacian, spectrum

__all__ = [
    "Mesh",
    "MeshReport",
    "load_mesh",
    "make_mesh",
    "validate_mesh",
    "normalize_scale",
    "Spectrum",
    "laplacian",
    "eigenpairs",
    "spectrum",
    "DESCRIPTORS",
    "get_descriptor",
    "descriptor_distance",
    "METRICS",
    "get_metric",
    "HeatGeodesics",
    "FPSResult",
    "farthest_point_sampling",
    "fps",
    "ShapeData",
    "prepare_shape",
    "prepare_shapes",
    "cache_dir",
    "cache_info",
    "clear_cache",
]
