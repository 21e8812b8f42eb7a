"""Grid and finite-difference operators on a uniform 1D grid (Cartesian or polar).

The one linear problem of the steady NGF model is, at every node i,

    a_i (g_i - f_i) = k_i lap(g)_i,        lap(g) = (1/r) d/dr (r dg/dr)   (polar)
                                            lap(g) = d^2 g / dy^2           (Cartesian)

with a_i >= 0 (here |mu - mu_s|), k_i > 0 (A^2 d^2 shape(mu)) and f_i the local fluidity. It is
discretised conservatively (second order) as

    lap(g)_i = [r_{i+1/2} (g_{i+1} - g_i) - r_{i-1/2} (g_i - g_{i-1})] / (r_i h^2),

(r = 1 in Cartesian coordinates), a tridiagonal system solved in O(n) by LAPACK's banded LU
(``scipy.linalg.solve_banded``, imported at the first solve: the module itself imports numpy only).
A Dirichlet boundary fixes g at the end node; a Neumann boundary (dg/dn = 0) uses the mirror
ghost node g_{-1} = g_1, which keeps the scheme second order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BoundaryCondition:
    """``kind`` is ``"neumann"`` (dg/dn = 0) or ``"dirichlet"`` (g = ``value``)."""

    kind: str
    value: float = 0.0

    def __post_init__(self):
        if self.kind not in ("neumann", "dirichlet"):
            raise ValueError(f"boundary condition kind {self.kind!r}: must be neumann or dirichlet")


NEUMANN = BoundaryCondition("neumann")


def uniform_grid(low: float, high: float, nodes: int) -> np.ndarray:
    """``nodes`` equally spaced points from ``low`` to ``high`` inclusive (nodes >= 3)."""
    if int(nodes) != nodes or nodes < 3:
        raise ValueError(f"nodes = {nodes!r}: must be an integer >= 3")
    return np.linspace(low, high, int(nodes))


def cumulative_trapezoid(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Integral of y from x[0] to each node (trapezoid rule, second order); 0 at x[0]."""
    out = np.zeros_like(y, dtype=float)
    np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(x), out=out[1:])
    return out


def laplacian_bands(x: np.ndarray, polar: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coefficients (lower, diag, upper) of lap(g)_i for the interior stencil at every node.

    At the end nodes the outward neighbour is the mirror ghost (used by Neumann boundaries).
    """
    h = x[1] - x[0]
    if polar:
        r_minus = x - 0.5 * h
        r_plus = x + 0.5 * h
        lower = r_minus / (x * h * h)
        upper = r_plus / (x * h * h)
    else:
        lower = np.full_like(x, 1.0 / (h * h))
        upper = lower.copy()
    return lower, -(lower + upper), upper


def solve_screened_poisson(
    x: np.ndarray,
    a: np.ndarray,
    k: np.ndarray,
    f: np.ndarray,
    low: BoundaryCondition,
    high: BoundaryCondition,
    polar: bool = False,
) -> np.ndarray:
    """Solve a (g - f) = k lap(g) on the uniform grid ``x`` with boundary conditions at both ends.

    ``a >= 0`` and ``k > 0`` node-wise. If a = 0 everywhere and both ends are Neumann the problem
    fixes g only up to a constant; the answer returned is then g = f (the mu -> mu_s limit).
    """
    n = x.size
    lower, diag, upper = laplacian_bands(x, polar)
    # row i:  -k_i lower_i g_{i-1} + (a_i - k_i diag_i) g_i - k_i upper_i g_{i+1} = a_i f_i
    sub = -k * lower
    main = a - k * diag
    sup = -k * upper
    rhs = a * f
    if np.all(a == 0) and low.kind == high.kind == "neumann":
        return np.array(f, dtype=float)
    bands = np.zeros((3, n))
    # mirror ghost: the missing neighbour's coefficient folds onto the inward neighbour
    sup_0 = sup[0] + sub[0]
    sub_last = sub[-1] + sup[-1]
    if low.kind == "dirichlet":
        main[0], sup_0, rhs[0] = 1.0, 0.0, low.value
    if high.kind == "dirichlet":
        main[-1], sub_last, rhs[-1] = 1.0, 0.0, high.value
    bands[0, 1] = sup_0
    bands[0, 2:] = sup[1:-1]
    bands[1] = main
    bands[2, :-2] = sub[1:-1]
    bands[2, -2] = sub_last
    from scipy.linalg import solve_banded  # (0.2-0.4 s of import, paid by the first solve only)

    g = solve_banded((1, 1), bands, rhs, overwrite_ab=True, overwrite_b=True, check_finite=False)
    if low.kind == "dirichlet":  # exactly, not up to round-off of the LU
        g[0] = low.value
    if high.kind == "dirichlet":
        g[-1] = high.value
    return g
