"""Shape stages of the pipeline, each a plain function from arrays to arrays.

=================  ==========================================================
module             stage
=================  ==========================================================
``mesh``           load, validate, components, scale normalisation
``spectral``       Laplace--Beltrami operator and eigenpairs
``descriptors``    pointwise descriptors (eigenfunctions, |φ|, HKS, WKS), ``d_F``
``metric``         geodesic / spectral distances between samples
``sampling``       farthest-point sampling in geodesic distance
``symmetry``       sign sequences, symmetries and orientation (Sec. 5.3)
``prepare``        stages 1--3 of one shape (or a pair, in two processes): ``ShapeData``
=================  ==========================================================
"""

from .descriptors import DESCRIPTORS, descriptor_distance, get_descriptor
from .mesh import Mesh, load_mesh, make_mesh, normalize_scale, validate_mesh
from .metric import METRICS, HeatGeodesics, get_metric
from .prepare import ShapeData, prepare_shape, prepare_shapes
from .sampling import FPSResult, farthest_point_sampling, fps
from .spectral import Spectrum, eigenpairs, laplacian, spectrum
from .symmetry import SignEstimate, SignSequence, estimate_sign_sequences

__all__ = [
    "Mesh",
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
    "SignEstimate",
    "SignSequence",
    "estimate_sign_sequences",
    "ShapeData",
    "prepare_shape",
    "prepare_shapes",
]
