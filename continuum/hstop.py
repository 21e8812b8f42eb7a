"""Stopping height H_stop of an inclined chute from the linear stability of the static layer g = 0.

In a uniform layer on a slope theta, mu = tan(theta) at every depth. Linearising the dynamic
fluidity equation (:mod:`continuum.dynamic`, form kh2015) about g = 0 drops the g^2 term:

    t0 dg/dt = A^2 d^2 d^2g/dz^2 + (tan(theta) - mu_s) g

The layer at rest is unstable (it flows) when the largest eigenvalue ``growth rate`` of the
right-hand side is positive, i.e. when A^2 d^2 kappa_1(H) < tan(theta) - mu_s, with kappa_1 the
smallest eigenvalue of -d^2/dz^2 under the fluidity boundary conditions. For g = 0 at the base and
dg/dz = 0 at the surface, kappa_1 = (pi / 2H)^2 and

    H_stop = (pi / 2) A d / sqrt(tan(theta) - mu_s).

:func:`hstop_numeric` finds H_stop for any of the conditions ``zero``, ``neumann``, ``gloc`` from
the largest eigenvalue on a uniform 1D grid (nodes at base and surface; Dirichlet nodes removed;
Neumann by the mirror ghost node, as in :mod:`continuum.operators`). Special cases: tan(theta) <=
mu_s gives H_stop = inf (never flows); a boundary where g = 0 is not a solution (``gloc`` at the
base, where p > 0 so g_loc > 0; or a nonzero ``{value: ...}``) or Neumann at both ends gives
H_stop = 0 (flows at any depth). ``gloc`` at the surface is g = 0 (p = 0 there).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import eigh_tridiagonal

from continuum.options import HSTOP_NODES
from continuum.roots import brent
from granular_case.case import CaseError


class HStopError(ValueError):
    """Bad input to the stopping-height calculation."""


def hstop_analytic(theta_deg: float, mu_s: float, A: float, d: float) -> float:
    """(pi/2) A d / sqrt(tan(theta) - mu_s) (length units of d); inf if tan(theta) <= mu_s."""
    excess = math.tan(math.radians(theta_deg)) - mu_s
    if excess <= 0:
        return math.inf
    return 0.5 * math.pi * A * d / math.sqrt(excess)


def hstop_analytic_bc(theta_deg: float, mu_s: float, A: float, d: float, base="zero",
                     surface="neumann") -> float:
    """Closed form of H_stop for the case's conditions: the longest mode of -d^2/dz^2 is
    kappa_1 = (pi / 2H)^2 (one end g = 0, the other zero flux), (pi / H)^2 (g = 0 at both), so
    H_stop = (pi/2) A d / sqrt(tan(theta) - mu_s), twice that, 0 (no g = 0 end, or a nonzero
    boundary fluidity) or inf (tan(theta) <= mu_s)."""
    kinds = (_kind(base, "base"), _kind(surface, "surface"))
    single = hstop_analytic(theta_deg, mu_s, A, d)
    if math.isinf(single):
        return single
    if "nonzero" in kinds or kinds == ("neumann", "neumann"):
        return 0.0
    return 2.0 * single if kinds == ("zero", "zero") else single


def _kind(bc, where: str) -> str:
    """'zero' | 'neumann' | 'nonzero': whether g = 0 satisfies the condition ``bc``."""
    if bc == "neumann":
        return "neumann"
    if bc == "zero" or (isinstance(bc, dict) and bc.get("value") == 0):
        return "zero"
    if bc == "gloc":
        return "zero" if where == "surface" else "nonzero"
    if isinstance(bc, dict) and isinstance(bc.get("value"), int | float):
        return "nonzero"
    raise HStopError(f"fluidity_bc.{where} = {bc!r}: must be neumann, zero, gloc or {{value: x}}")


def growth_rate(H: float, excess: float, stiffness: float, base: str = "zero",
                surface: str = "neumann", nodes: int = HSTOP_NODES) -> float:
    """Largest eigenvalue (per t0) of stiffness d^2/dz^2 + excess on [0, H] with g = 0 at ends
    of kind 'zero' and dg/dz = 0 at ends of kind 'neumann' (stiffness in length^2)."""
    if nodes < 3:
        raise HStopError(f"nodes = {nodes}: need >= 3")
    h = H / (nodes - 1)
    c = stiffness / h**2
    diag = np.full(nodes, -2.0 * c)
    sub = np.full(nodes - 1, c)  # A[i+1, i]
    sup = np.full(nodes - 1, c)  # A[i, i+1]
    if base == "neumann":
        sup[0] = 2.0 * c  # mirror ghost g_{-1} = g_1
    if surface == "neumann":
        sub[-1] = 2.0 * c
    first = 1 if base == "zero" else 0
    last = nodes - 1 if surface == "zero" else nodes
    diag, sub, sup = diag[first:last], sub[first:last - 1], sup[first:last - 1]
    off = np.sqrt(sub * sup)  # similar symmetric matrix (sub * sup > 0)
    top = eigh_tridiagonal(diag, off, eigvals_only=True, select="i",
                           select_range=(diag.size - 1, diag.size - 1))
    return float(top[0]) + excess


def hstop_numeric(theta_deg: float, mu_s: float, A: float, d: float, base="zero",
                  surface="neumann", nodes: int = HSTOP_NODES) -> float:
    """H_stop (length) from the sign change of :func:`growth_rate` in H (see module docstring)."""
    excess = math.tan(math.radians(theta_deg)) - mu_s
    kinds = (_kind(base, "base"), _kind(surface, "surface"))
    if excess <= 0:
        return math.inf
    if "nonzero" in kinds or kinds == ("neumann", "neumann"):
        return 0.0
    stiffness = (A * d) ** 2
    low = 1e-3 * A * d
    high = 10.0 * A * d / math.sqrt(excess)
    while growth_rate(high, excess, stiffness, *kinds, nodes) <= 0:
        high *= 2.0
    return brent(lambda H: growth_rate(H, excess, stiffness, *kinds, nodes), low, high,
                 xtol=1e-12 * high, rtol=1e-14)[0]


def hstop_case(case: dict, nodes: int = HSTOP_NODES) -> float:
    """H_stop of a validated inclined_chute case (``material`` mu_s, A, d; ``fluidity_bc``)."""
    if case.get("geometry") != "inclined_chute":
        raise CaseError(f"case '{case.get('name')}': key 'geometry' = {case.get('geometry')!r}: "
                        "H_stop needs inclined_chute")
    material = case.get("material", {})
    for key in ("mu_s", "A"):
        if key not in material:
            raise CaseError(f"case '{case.get('name')}': missing key 'material.{key}' for H_stop")
    bc = case.get("fluidity_bc", {})
    return hstop_numeric(float(case["domain"]["theta_deg"]), float(material["mu_s"]),
                         float(material["A"]), float(material.get("d", 1.0)),
                         bc.get("base", "neumann"), bc.get("surface", "neumann"), nodes)
