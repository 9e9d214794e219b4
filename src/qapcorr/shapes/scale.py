"""Scale normalisation of a mesh: unit area or unit geodesic diameter.

Its own module because the diameter needs geodesics (:mod:`.distances`), which need the mesh
(:mod:`.mesh`): keeping it in ``mesh`` made an import cycle.
"""

from __future__ import annotations

import numpy as np

from .distances import geodesic_diameter
from .mesh import Mesh

__all__ = ["normalize_scale"]


def normalize_scale(mesh: Mesh, mode: str = "area", *, diameter: float | None = None
                    ) -> tuple[Mesh, float]:
    """Scale ``mesh`` to unit area or unit maximal geodesic distance.

    Parameters
    ----------
    mesh : Mesh
    mode : {"area", "diameter"}
        ``"area"``: unit surface area. ``"diameter"``: unit maximal geodesic distance (the
        paper's normalisation); the diameter is estimated by a heat-method double sweep unless
        given.
    diameter : float, optional
        A known geodesic diameter of ``mesh`` (skips the estimate).

    Returns
    -------
    mesh : Mesh
        The scaled mesh.
    factor : float
        The factor applied to the coordinates.
    """
    if mode == "area":
        factor = 1.0 / np.sqrt(mesh.area)
    elif mode == "diameter":
        if diameter is None:
            diameter = geodesic_diameter(mesh)
        if not diameter > 0:
            raise ValueError(f"{mesh.name}: geodesic diameter must be > 0, got {diameter}")
        factor = 1.0 / float(diameter)
    else:
        raise ValueError(f"scale mode must be 'area' or 'diameter', got {mode!r}")
    return mesh.scaled(factor), float(factor)
