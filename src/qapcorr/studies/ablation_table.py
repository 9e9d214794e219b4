"""The ablation's table: one :class:`AblationRow` per solver and variant, in an
:class:`AblationResult` that renders Markdown and JSON (:mod:`qapcorr.studies.ablation` fills it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["AblationRow", "AblationResult", "VARIANTS", "VARIANT_LABELS"]

#: The minimised objectives, in table order.
VARIANTS: tuple[str, ...] = ("Dis", "Dis_l", "Dis_q", "abs")

#: Row labels of the Markdown table.
VARIANT_LABELS: dict[str, str] = {
    "Dis": "Dis (eig)",
    "Dis_l": "Dis_l only (λ=0)",
    "Dis_q": "Dis_q only (b=0)",
    "abs": "Dis with |φ|",
}

@dataclass(eq=False)
class AblationRow:
    """One minimiser, measured on the reference problem.

    Attributes
    ----------
    solver : str
    exact : bool
        Whether the solver is exact (proves optimality given time).
    variant : str
        One of :data:`VARIANTS`.
    dis_l, dis_q, dis : float
        The reference problem's pieces for the minimiser.
    error : float or None
        Mean geodesic error (√area units) when a ground truth was given.
    time_s : float
        Solver wall time.
    status : str
        Solver status on the variant's own problem.
    gap : float or None
        Relative gap on the variant's own problem (exact solvers).
    assignment : ndarray of int64
    frame : str
        ``"primary"`` or ``"symmetric"``: the reference problem the measures come from.
    primary_measures : tuple of float
        ``(Dis_l, Dis_q, Dis)`` on the primary reference problem.
    """

    solver: str
    exact: bool
    variant: str
    dis_l: float
    dis_q: float
    dis: float
    error: float | None
    time_s: float
    status: str
    gap: float | None
    assignment: np.ndarray
    frame: str = "primary"
    primary_measures: tuple[float, float, float] | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record."""
        return {
            "solver": self.solver, "exact": self.exact, "variant": self.variant,
            "label": VARIANT_LABELS[self.variant], "Dis_l": self.dis_l, "Dis_q": self.dis_q,
            "Dis": self.dis, "error": self.error, "time_s": self.time_s,
            "status": self.status, "gap": _finite(self.gap),
            "assignment": self.assignment.tolist(), "frame": self.frame,
            "primary_measures": None if self.primary_measures is None else
            list(self.primary_measures),
        }


@dataclass(eq=False)
class AblationResult:
    """Output of :func:`run_ablation`.

    Attributes
    ----------
    rows : list of AblationRow
        Solver by solver, variants in :data:`VARIANTS` order.
    params : dict
        The run's parameters (shapes, sizes, λ, signs...).
    sampling_floor : float or None
        Lowest reachable error for these samples (√area units), with ground truth.
    """

    rows: list[AblationRow]
    params: dict[str, Any] = field(default_factory=dict)
    sampling_floor: float | None = None

    def row(self, solver: str, variant: str) -> AblationRow:
        """The row of ``solver`` and ``variant`` (KeyError when absent)."""
        for r in self.rows:
            if r.solver == solver and r.variant == variant:
                return r
        raise KeyError((solver, variant))

    def for_solver(self, solver: str) -> dict[str, AblationRow]:
        """``{variant: row}`` of one solver."""
        return {r.variant: r for r in self.rows if r.solver == solver}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``{"params", "sampling_floor", "rows"}``."""
        return {"params": self.params, "sampling_floor": self.sampling_floor,
                "rows": [r.to_dict() for r in self.rows]}

    def to_markdown(self, digits: int = 4) -> str:
        """The table: one line per solver and minimiser; ``Dis_*`` of the reference problem."""
        p = self.params
        best = p.get("frames") == "best" and p.get("signs_sym")
        frames = (f"primary signs {_sign_str(p.get('signs'))}, symmetric "
                  f"{_sign_str(p.get('signs_sym'))}; each row measured in the frame that fits "
                  "it" if best else f"primary signs {_sign_str(p.get('signs'))}")
        head = (f"Ablation {p.get('x', 'X')} → {p.get('y', 'Y')}: {p.get('n_x')}×{p.get('n_y')} "
                f"samples, k={p.get('k')}, λ={p.get('lam')}, {frames}; Dis_l, Dis_q, Dis "
                "measured on the combined eig problem (Dis = Dis_l + λ·Dis_q)")
        lines = [head, ""]
        lines.append("| solver | minimiser | frame | Dis_l | Dis_q | Dis | error (√area) "
                     "| time (s) | status |")
        lines.append("|---|---|---|---:|---:|---:|---:|---:|---|")
        for r in self.rows:
            err = "–" if r.error is None else f"{r.error:.{digits}f}"
            if r.error is None and r.frame == "symmetric" and p.get("gt"):
                err = "– (no mirrored GT)"
            status = r.status if r.gap is None or r.status == "optimal" or not math.isfinite(
                r.gap) else f"{r.status} (gap {100 * r.gap:.1f}%)"
            label = VARIANT_LABELS[r.variant].replace("|", "\\|")  # a pipe would end the cell
            lines.append(f"| {r.solver} | {label} | {r.frame} | "
                         f"{r.dis_l:.{digits}f} | "
                         f"{r.dis_q:.{digits}f} | {r.dis:.{digits}f} | {err} | "
                         f"{r.time_s:.2f} | {status} |")
        if self.sampling_floor is not None:
            lines.append("")
            lines.append(f"Sampling floor (best available y sample for each x): "
                         f"{self.sampling_floor:.{digits}f}·√area")
        return "\n".join(lines)


def _sign_str(signs) -> str:
    if not signs:
        return "-"
    return "".join("+" if s > 0 else "-" for s in signs)


def _finite(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


