"""QAPLIB files: ``.dat`` (n, then A, then B) and ``.sln`` (n, value, 1-based permutation).

QAPLIB's objective is ``sum_ij A[i, j] B[p_i, p_j]``: Koopmans--Beckmann with ``C = A[i,m] B[j,n]``,
bijective, λ = 1, no linear term (Burkard, Karisch & Rendl 1997).

The readers are strict: numbers are plain ASCII decimals (``12``, ``-3``, ``4.5e2``; no ``nan``,
``inf``, ``0x10`` or ``1_000``), and every malformed file raises ``ValueError`` naming the file
and the problem (a missing one raises ``FileNotFoundError``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.problem import QAPProblem

__all__ = ["read_qaplib", "read_qaplib_arrays", "read_sln", "qaplib_value", "check_solution",
           "SolutionCheck"]

#: A plain ASCII integer (the sizes and the permutation entries).
_INT = re.compile(r"[+-]?[0-9]+")
#: The separators between numbers.
_SPACE = re.compile(r"[ \t\n\r\f\v]+")
#: A plain ASCII decimal number (the matrix entries and the objective value).
_NUM = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")


def _tokens(path: Path) -> list[str]:
    """The whitespace-separated tokens of a text file, with precise errors."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    if path.is_dir():
        raise ValueError(f"{path}: is a directory, not a QAPLIB file")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"{path}: cannot be read ({exc.strerror or exc})") from exc
    try:
        if b"\x00" in data:
            raise UnicodeDecodeError("utf-8", data, data.index(b"\x00"), 0, "NUL byte")
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a text file (binary data at byte {exc.start})") from None
    # ASCII whitespace only: str.split would also split on \x1c-\x1f, \x85, U+2028...,
    # silently accepting a corrupted file.
    toks = [t for t in _SPACE.split(text) if t]
    if not toks:
        raise ValueError(f"{path}: empty file")
    return toks


def _int(tok: str, path: Path, what: str) -> int:
    if _INT.fullmatch(tok) is None:
        raise ValueError(f"{path}: {what} must be an integer, got {tok[:40]!r}")
    if len(tok.lstrip("+-")) > 18:
        raise ValueError(f"{path}: {what} is too large, got {tok[:40]!r}")
    return int(tok)


def _numbers(toks: list[str], path: Path, what: str) -> np.ndarray:
    """``toks`` as floats; ``ValueError`` naming the first token that is not a plain number."""
    for k, t in enumerate(toks):
        if _NUM.fullmatch(t) is None:
            raise ValueError(f"{path}: non-numeric {what} {t[:40]!r} (number {k + 1})")
    values = np.array(toks, dtype=float)
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{path}: every {what} must be finite (a number overflows float64)")
    return values


def read_qaplib_arrays(path) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` from a QAPLIB ``.dat`` file.

    Parameters
    ----------
    path : str or Path
        The ``.dat`` file: ``n``, then ``n*n`` entries of ``A``, then ``n*n`` of ``B``.

    Returns
    -------
    A, B : ndarray, shape (n, n)
        The flow and distance matrices.

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    ValueError
        A directory, an unreadable or binary file, an empty file, a size that is not an
        integer ``>= 1``, the wrong count of entries, or an entry that is not a finite number.
    """
    path = Path(path)
    toks = _tokens(path)
    n = _int(toks[0], path, "the size n (first number)")
    if n < 1:
        raise ValueError(f"{path}: the size n must be >= 1, got {n}")
    need = 2 * n * n
    if len(toks) - 1 != need:
        raise ValueError(
            f"{path}: n={n} needs {need} matrix entries (two {n}x{n} matrices), "
            f"found {len(toks) - 1}"
        )
    values = _numbers(toks[1:], path, "matrix entry")
    return values[: n * n].reshape(n, n), values[n * n:].reshape(n, n)


def read_qaplib(path) -> QAPProblem:
    """A :class:`QAPProblem` from a QAPLIB ``.dat`` file (see :func:`read_qaplib_arrays`)."""
    A, B = read_qaplib_arrays(path)
    return QAPProblem.from_koopmans_beckmann(A, B, lam=1.0, constraints="bijective",
                                             name=Path(path).stem)


def read_sln(path) -> tuple[int, float, np.ndarray]:
    """``(n, value, permutation)`` from a ``.sln`` file; the permutation is made 0-based.

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    ValueError
        Anything else wrong with it: a size that is not an integer ``>= 1``, a value that is not
        a finite number, the wrong count of entries, or entries that are not a permutation of
        ``1..n``.
    """
    path = Path(path)
    toks = _tokens(path)
    if len(toks) < 2:
        raise ValueError(f"{path}: a .sln file needs n, the value and a permutation")
    n = _int(toks[0], path, "the size n")
    if n < 1:
        raise ValueError(f"{path}: the size n must be >= 1, got {n}")
    if _NUM.fullmatch(toks[1]) is None:
        raise ValueError(f"{path}: the objective value must be a number, got {toks[1][:40]!r}")
    value = float(toks[1])
    if not np.isfinite(value):
        raise ValueError(f"{path}: the objective value must be finite, got {toks[1][:40]!r}")
    if len(toks) - 2 != n:
        raise ValueError(f"{path}: n={n} needs {n} permutation entries, found {len(toks) - 2}")
    perm = np.array([_int(t, path, "a permutation entry") for t in toks[2:]], dtype=np.int64) - 1
    if sorted(perm.tolist()) != list(range(n)):
        raise ValueError(f"{path}: not a permutation of 1..{n}")
    return n, value, perm


def qaplib_value(problem: QAPProblem, perm) -> float:
    """The QAPLIB objective of a 0-based permutation (``problem.objective`` with a size check)."""
    perm = np.asarray(perm)
    if perm.shape != (problem.n_x,):
        raise ValueError(
            f"permutation has {perm.size} entries but the problem has n={problem.n_x}"
        )
    return problem.objective(perm)


@dataclass(frozen=True)
class SolutionCheck:
    """The verdict of :func:`check_solution` on a ``.sln`` file.

    Attributes
    ----------
    path : str
        The ``.sln`` file.
    value : float
        The objective value the file claims.
    objective : float
        The objective its permutation actually has on the problem.
    permutation : ndarray of int
        The file's permutation, 0-based, as stored.
    matches : bool
        True when the claimed value is the objective of the permutation, or of its inverse.
    inverted : bool
        True when only the inverse permutation gives the value (QAPLIB's ``kra30a`` and
        ``tho30`` store it that way); ``objective`` is then the inverse's.
    """

    path: str
    value: float
    objective: float
    permutation: np.ndarray
    matches: bool
    inverted: bool = False

    def message(self) -> str:
        """One line for people: whether the file's value is right."""
        if self.matches:
            how = " (stored as the inverse permutation)" if self.inverted else ""
            return f"{self.path}: value {self.value:g} matches its permutation{how}"
        return (f"{self.path}: claims value {self.value:g} but its permutation has objective "
                f"{self.objective:g} on this problem (wrong .sln for this .dat?)")


def check_solution(problem: QAPProblem, sln_path, *, rtol: float = 1e-9,
                   strict: bool = False) -> SolutionCheck:
    """Check a QAPLIB ``.sln`` file against a problem.

    Parameters
    ----------
    problem : QAPProblem
        The problem the solution claims to solve (usually :func:`read_qaplib` of the ``.dat``).
    sln_path : str or Path
        The ``.sln`` file.
    rtol : float
        Relative tolerance of the value comparison.
    strict : bool
        Raise ``ValueError`` on a value mismatch instead of reporting it.

    Returns
    -------
    SolutionCheck
        The claimed value, the recomputed objective and whether they agree.

    Raises
    ------
    FileNotFoundError
        ``sln_path`` does not exist.
    ValueError
        A malformed ``.sln`` file; a size that differs from the problem's (``n_x`` and
        ``n_y`` must both equal the ``.sln``'s n); a value mismatch when ``strict``.
    """
    n, value, perm = read_sln(sln_path)
    if (problem.n_x, problem.n_y) != (n, n):
        raise ValueError(
            f"{sln_path}: a solution for n={n}, but the problem has n_x={problem.n_x}, "
            f"n_y={problem.n_y} (wrong .sln for this .dat?)"
        )
    if not problem.constraints.is_feasible(perm, problem.n_y):
        raise ValueError(
            f"{sln_path}: its permutation is not feasible for the {problem.constraints.name} "
            "constraints of the problem"
        )
    tol = rtol * max(1.0, abs(value))
    obj = problem.objective(perm)
    inverse = np.argsort(perm)
    inv_obj = problem.objective(inverse)
    if abs(obj - value) <= tol:
        check = SolutionCheck(str(sln_path), value, obj, perm, True, False)
    elif abs(inv_obj - value) <= tol:
        check = SolutionCheck(str(sln_path), value, inv_obj, perm, True, True)
    else:
        check = SolutionCheck(str(sln_path), value, obj, perm, False, False)
    if strict and not check.matches:
        raise ValueError(check.message())
    return check
