"""Time-dependent granular fluidity in 1D for a given stress field (mu, p) on the solver's grid.

Two forms (t0: the model's time scale; g: fluidity, 1/time; lap: Cartesian or polar Laplacian):

* ``kh2015`` (Kamrin & Henann, Soft Matter 11, 179, 2015), linear law mu = mu_s + b I:

      t0 dg/dt = A^2 d^2 lap(g) - (mu_s - mu) g - b sqrt(rho_s d^2 / p) mu g^2

  g = 0 is always a solution (a static layer), which gives the stopping height H_stop
  (:mod:`continuum.hstop`). Its steady state is *not* identical to the steady NGF equation of
  :mod:`continuum.operators` / the steady solver: for mu > mu_s its reaction term is
  (mu - mu_s)(g / g_loc)(g_loc - g) instead of (mu - mu_s)(g_loc - g), and for mu < mu_s it has
  the extra sink b sqrt(rho_s d^2/p) mu g^2. The two agree where g is close to g_loc.
  1/sqrt(p) is averaged over each node's control volume (:func:`mean_inverse_sqrt`), finite
  at a free surface where p = 0.
* ``steady_ngf``: t0 dg/dt = stiffness(mu) lap(g) - |mu - mu_s| (g - g_loc), whose steady state is
  exactly the steady solver's equation (any local law; stiffness = A^2 d^2 shape(mu)).

Time stepping (linearly implicit, positivity preserving, stable for any step): with the
reaction split as source g - (sink + q g) g (source, sink, q >= 0; q g^2 is the kh2015 quadratic
term, linearised by Newton: q g^2 ~ q (2 g^n g^{n+1} - (g^n)^2)),

    (1/dtau + sink + 2 q g^n) g^{n+1} - k lap(g^{n+1}) = g^n / dtau + source g^n + q (g^n)^2

with dtau = dt / t0: an M-matrix with a non-negative right-hand side, tridiagonal, solved by the
banded LU of :func:`continuum.operators.solve_screened_poisson` (O(n)). A fixed point of the step is
a steady state of the equation. :func:`evolve` takes fixed steps; :func:`relax` grows the step
geometrically from a time-accurate start (implicit stepping with growing steps, "pseudo-transient
continuation") until the steady residual :func:`residual` is below a tolerance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from continuum.geometries import make_geometry
from continuum.operators import BoundaryCondition, laplacian_bands, solve_screened_poisson
from continuum.options import (
    DEFAULT_FORM,
    DEFAULT_NODES,
    FORMS,
    RELAX_DT,
    RELAX_GROWTH,
    RELAX_MAX_STEPS,
    RELAX_T0,
    RELAX_TOL,
)
from continuum.rheology import LinearLaw, Material, material_from_case
from continuum.steady import balance_walls, boundary_condition
from granular_case.case import validate_case


class DynamicError(ValueError):
    """Bad input to the dynamic fluidity solver."""


@dataclass
class FluidityProblem:
    """The 1D problem: uniform grid ``x`` (length), stress ratio ``mu``, pressure ``p`` (stress),
    the material and the fluidity boundary conditions at the low and high end of ``x``."""

    x: np.ndarray
    mu: np.ndarray
    p: np.ndarray
    material: Material
    low: BoundaryCondition
    high: BoundaryCondition
    polar: bool = False
    form: str = DEFAULT_FORM

    def __post_init__(self):
        if self.form not in FORMS:
            raise DynamicError(f"form {self.form!r}: must be one of {', '.join(FORMS)}")
        if self.material.A is None:
            raise DynamicError("material.A (nonlocal amplitude) is required for the fluidity")
        if self.form == "kh2015" and not isinstance(self.material.law, LinearLaw):
            raise DynamicError("form 'kh2015' is written for the linear law (material.b); "
                               "use form 'steady_ngf' for Jop's law")
        self.x, self.mu, self.p = (np.asarray(a, dtype=float) for a in (self.x, self.mu, self.p))
        if not (self.x.shape == self.mu.shape == self.p.shape) or self.x.ndim != 1:
            raise DynamicError("x, mu and p must be 1D arrays of one length")
        if np.any(self.p < 0):
            raise DynamicError("pressure p must be >= 0 (compressive-positive)")

    @property
    def stiffness(self) -> np.ndarray:
        """Coefficient of lap(g) (length^2)."""
        if self.form == "kh2015":
            return np.full_like(self.x, (self.material.A * self.material.d) ** 2)
        return self.material.stiffness(self.mu)

    def reaction(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(source, sink) with reaction = source * g - sink * g; both >= 0 (dimensionless).

        For ``steady_ngf`` the source is returned per unit g, as |mu - mu_s| g_loc / g is not
        defined at g = 0: see :meth:`constant_source`.
        """
        source, sink, q = self.reaction_parts()
        return source, sink + q * g

    def reaction_parts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(source, sink, q): reaction = source g - sink g - q g^2 (+ constant_source)."""
        excess = self.mu - self.material.mu_s
        if self.form == "steady_ngf":
            return np.zeros_like(self.x), np.abs(excess), np.zeros_like(self.x)
        d, rho_s, b = self.material.d, self.material.rho_s, self.material.law.b
        quadratic = b * d * math.sqrt(rho_s) * self.mu * mean_inverse_sqrt(self.x, self.p)
        return np.maximum(excess, 0.0), np.maximum(-excess, 0.0), quadratic

    def constant_source(self) -> np.ndarray:
        """The g-independent source (1/time): |mu - mu_s| g_loc for ``steady_ngf``, else 0."""
        if self.form == "steady_ngf":
            return np.abs(self.mu - self.material.mu_s) * self.material.local_fluidity(
                self.mu, self.p)
        return np.zeros_like(self.x)


def mean_inverse_sqrt(x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Mean of p^(-1/2) over each node's control volume (p linear between nodes), 1/sqrt(stress).

    Over a segment where p goes linearly from p_a to p_b the mean of p^(-1/2) is
    2 / (sqrt(p_a) + sqrt(p_b)): finite at a free surface (p = 0 at the end node), where the
    pointwise value is infinite. Equal to 1/sqrt(p) where p is uniform. A node whose whole
    control volume has p = 0 gets a huge finite value (g = 0 there in practice).
    """
    root = np.sqrt(p)
    mid = np.sqrt(0.5 * (p[1:] + p[:-1]))  # sqrt of p at the midpoints
    half = np.diff(x) / 2.0
    with np.errstate(divide="ignore"):
        left = 2.0 / (root[1:] + mid)  # on [x_{i-1/2}, x_i] for i >= 1
        right = 2.0 / (root[:-1] + mid)  # on [x_i, x_{i+1/2}] for i <= n - 2
    total = np.zeros_like(p)
    length = np.zeros_like(p)
    total[1:] += left * half
    length[1:] += half
    total[:-1] += right * half
    length[:-1] += half
    mean = total / length
    return np.where(np.isfinite(mean), mean, 1e150)


def problem_from_case(case: dict, form: str = DEFAULT_FORM, nodes: int = DEFAULT_NODES,
                      wall_mu: float | None = None) -> FluidityProblem:
    """The fluidity problem of a case at fixed stress: the steady solver's grid, stress field
    and boundary conditions (continuum.geometries, continuum.steady.boundary_condition).

    Wall-driven flows need the wall stress ratio: ``loading.shear_stress`` (stress control) or
    ``wall_mu`` (e.g. the steady solver's ``solver.wall_mu`` for velocity control).
    """
    return setup_from_case(case, form, nodes, wall_mu)[0]


def setup_from_case(case: dict, form: str = DEFAULT_FORM, nodes: int = DEFAULT_NODES,
                    wall_mu: float | None = None):
    """(problem, geometry, wall_mu) of :func:`problem_from_case`. A vertical chute with unequal
    wall conditions gets its plane of zero shear stress from the steady nonlocal solution."""
    case = validate_case(case)
    material = material_from_case(case, "nonlocal")
    geometry = make_geometry(case, material)
    if geometry.wall_driven and wall_mu is None:
        if "shear_stress" not in geometry.loading:
            raise DynamicError(
                f"case '{case['name']}': velocity control ({geometry.drive_description()}): "
                "the dynamic solver runs at fixed stress; pass wall_mu (e.g. the steady "
                "solver's solver.wall_mu)")
        wall_mu = geometry.wall_mu_from_shear_stress()
    x = geometry.coordinates(int(nodes))
    if not geometry.wall_driven:
        balance_walls(geometry, material, "nonlocal", x)  # steady NGF (exact for steady_ngf)
        if form == "kh2015" and hasattr(geometry, "balance") and not geometry.symmetric:

            def kh_shear_rate(stress):  # no slip at both walls for the kh2015 steady state
                problem = _problem(geometry, material, x, stress, form)
                start = material.local_fluidity(stress.mu, stress.p) + 1e-3
                return stress.mu * relax(problem, start, tol=1e-14).g

            geometry.balance(x, kh_shear_rate)
            geometry.balance_info["zero_stress_plane_method"] += " (kh2015 steady state)"
    problem = _problem(geometry, material, x, geometry.stress(x, wall_mu), form)
    return problem, geometry, wall_mu


def _problem(geometry, material, x, stress, form) -> FluidityProblem:
    g_loc = material.local_fluidity(stress.mu, stress.p)
    low_name, high_name = geometry.boundaries
    bc = geometry.case["fluidity_bc"]
    return FluidityProblem(x, stress.mu, stress.p, material,
                           boundary_condition(bc[low_name], g_loc[0]),
                           boundary_condition(bc[high_name], g_loc[-1]),
                           polar=geometry.polar, form=form)


@dataclass
class DynamicResult:
    """Final fluidity ``g`` (1/time) at time ``t``; ``history``: (t, max g) after each step."""

    x: np.ndarray
    g: np.ndarray
    t: float
    steps: int
    converged: bool
    history: list[tuple[float, float]] = field(default_factory=list)
    residual: float | None = None  # relative steady residual of the final g (see residual())


def step(problem: FluidityProblem, g: np.ndarray, dtau: float) -> np.ndarray:
    """One linearly implicit step of length ``dtau`` (in units of t0; ``inf``: a Newton/Picard
    iteration of the steady equation)."""
    source, sink, q = problem.reaction_parts()
    inverse = 0.0 if math.isinf(dtau) else 1.0 / dtau
    a = inverse + sink + 2.0 * q * g
    rhs = inverse * g + source * g + q * g * g + problem.constant_source()
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(a > 0, rhs / a, 0.0)
    return solve_screened_poisson(problem.x, a, problem.stiffness, f, problem.low,
                                  problem.high, problem.polar)


def residual(problem: FluidityProblem, g: np.ndarray) -> float:
    """Relative steady residual of ``g`` (normwise backward error of the discrete steady equation).

    R = k lap(g) + source g - sink g - q g^2 + constant source (per t0) at the nodes not fixed by a
    Dirichlet condition (Neumann ends by the mirror ghost node); returned is
    max_i |R_i| / max_i S_i with S_i the sum of the magnitudes of the terms of R_i, the Laplacian
    stencil taken term by term (k |lower| |g_{i-1}| + k |diag| |g_i| + k |upper| |g_{i+1}|), so
    round-off of an exact solve gives ~1e-15 whatever the grid. 0 for g = 0 with no source.
    """
    g = np.asarray(g, dtype=float)
    lower, diag, upper = laplacian_bands(problem.x, problem.polar)
    left = np.empty_like(g)
    right = np.empty_like(g)
    left[1:], right[:-1] = g[:-1], g[1:]
    left[0], right[-1] = g[1], g[-2]  # mirror ghosts
    k = problem.stiffness
    source, sink, q = problem.reaction_parts()
    terms = (k * lower * left, k * diag * g, k * upper * right, source * g, -sink * g,
             -q * g * g, problem.constant_source())
    total = sum(terms)
    scale = sum(np.abs(term) for term in terms)
    keep = np.ones(g.size, dtype=bool)
    keep[0] = problem.low.kind != "dirichlet"
    keep[-1] = problem.high.kind != "dirichlet"
    top = float(np.max(scale[keep])) if keep.any() else 0.0
    return float(np.max(np.abs(total[keep]))) / top if top > 0 else 0.0


def evolve(problem: FluidityProblem, g0: np.ndarray, t0: float, dt: float, t_end: float,
           steady_tol: float | None = None) -> DynamicResult:
    """Integrate from ``g0`` with steps ``dt`` up to ``t_end`` (time units of ``t0``).

    With ``steady_tol`` it stops early once max|g^{n+1} - g^n| / dtau <= steady_tol * max(g)
    (relative rate of change per t0), or once max g underflows below 1e-300 (decayed to rest).
    """
    if not (t0 > 0 and dt > 0 and t_end >= 0):
        raise DynamicError(f"need t0 > 0, dt > 0, t_end >= 0 (got {t0}, {dt}, {t_end})")
    g = np.array(g0, dtype=float)
    if g.shape != problem.x.shape or np.any(g < 0) or not np.all(np.isfinite(g)):
        raise DynamicError("initial fluidity g0 must be finite, >= 0 and of the grid's length")
    dtau = dt / t0
    t, steps = 0.0, 0
    history: list[tuple[float, float]] = []
    n_steps = math.ceil(t_end / dt - 1e-12)
    converged = False
    for _ in range(n_steps):
        new = step(problem, g, dtau)
        steps += 1
        t += dt
        change = float(np.max(np.abs(new - g))) / dtau
        g = new
        history.append((t, float(g.max())))
        if steady_tol is not None and (change <= steady_tol * float(g.max()) or g.max() < 1e-300):
            converged = True
            break
    return DynamicResult(problem.x, g, t, steps, converged, history, residual(problem, g))


def relax(problem: FluidityProblem, g0: np.ndarray, t0: float = RELAX_T0, dt: float = RELAX_DT,
          growth: float = RELAX_GROWTH, t_end: float = math.inf, tol: float = RELAX_TOL,
          max_steps: int = RELAX_MAX_STEPS, dt_max: float = math.inf) -> DynamicResult:
    """Implicit stepping with growing steps from ``g0`` towards the steady state.

    Starts time-accurately with ``dt`` (time units of ``t0``), multiplies the step by ``growth``
    after each step (capped by ``dt_max`` and by ``t_end``, which the last step meets exactly) and
    stops once :func:`residual` <= ``tol`` (``converged``), once max g < 1e-300 (come to rest), or
    at ``t_end`` / ``max_steps`` (``converged`` then says whether the residual is below ``tol``).
    """
    if not (t0 > 0 and dt > 0 and growth >= 1 and t_end > 0 and tol > 0):
        raise DynamicError(f"need t0 > 0, dt > 0, growth >= 1, t_end > 0, tol > 0 (got t0 = {t0}"
                           f", dt = {dt}, growth = {growth}, t_end = {t_end}, tol = {tol})")
    g = np.array(g0, dtype=float)
    if g.shape != problem.x.shape or np.any(g < 0) or not np.all(np.isfinite(g)):
        raise DynamicError("initial fluidity g0 must be finite, >= 0 and of the grid's length")
    t, steps, history = 0.0, 0, []
    res = residual(problem, g)
    while steps < max_steps and t < t_end and res > tol:
        h = min(dt, dt_max, t_end - t)
        g = step(problem, g, h / t0)
        t = t_end if h == t_end - t else t + h
        steps += 1
        history.append((t, float(g.max())))
        res = residual(problem, g)
        if g.max() < 1e-300:
            res = 0.0
            break
        dt *= growth
    return DynamicResult(problem.x, g, t, steps, res <= tol, history, res)


def steady_state(problem: FluidityProblem, g0: np.ndarray, t0: float = 1.0, dt: float = 1e3,
                 tol: float = 1e-12, max_steps: int = 10_000) -> DynamicResult:
    """Relax to the steady state with large steps (``dt`` in units of ``t0``)."""
    result = evolve(problem, g0, t0, dt, dt * max_steps, steady_tol=tol)
    if not result.converged:
        raise DynamicError(f"no steady state within {max_steps} steps of dt = {dt}")
    return result
