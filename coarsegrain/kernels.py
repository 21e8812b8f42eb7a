"""One-dimensional coarse-graining kernels psi(u), u = field point minus particle position.

Every kernel is normalised, ``integral psi(u) du = 1``, and gives

* ``value(u)``       psi(u)
* ``derivative(u)``  dpsi/du (used for analytic gradients of the fields)
* ``cdf(u)``         C(u) = integral_{-inf}^{u} psi, so that the line integral of psi along a
  segment from y_a to y_b, ``integral_0^1 psi(y - y_a - s (y_b - y_a)) ds``, is
  ``(C(y - y_a) - C(y - y_b)) / (y_b - y_a)`` (see :meth:`Kernel.segment`).

``width`` is the Gaussian's standard deviation, or the half-width of the support for Lucy and
Heaviside (the meaning of ``--width`` in docs/contracts.md). A new kernel is a new subclass added to
:data:`KERNELS`.
"""

from __future__ import annotations

import functools
import math

import numpy as np


def ndtr(x):
    """Phi(x), the standard normal CDF, elementwise (scipy.special.ndtr's formula on the C
    library's erf / erfc: equal to it to round-off; no scipy import): 1/2 + erf(x/sqrt 2)/2 where
    |x| < sqrt 2, else erfc(|x|/sqrt 2)/2 (or 1 minus it, x > 0), exact in the far tail. Each
    element gets the one of math.erf / math.erfc that its branch takes (a Python call per
    element: the kernel samples at the end of a window are ~4·10^4 of them)."""
    x = np.asarray(x, dtype=float)
    z = x * math.sqrt(0.5)
    a = np.abs(z)
    near = a < 1.0
    far = ~near
    out = np.empty(x.shape)
    zn, af = z[near].tolist(), a[far].tolist()
    out[near] = 0.5 + 0.5 * np.fromiter(map(math.erf, zn), float, len(zn))
    tail = 0.5 * np.fromiter(map(math.erfc, af), float, len(af))
    out[far] = np.where(x[far] > 0, 1.0 - tail, tail)
    return out if out.ndim else float(out)


class Kernel:
    """Base class: a normalised, compactly supported 1D kernel of a given width."""

    name = "kernel"
    # segments shorter than this (in units of the width) are integrated by 2-point Gauss-Legendre
    # on point deposits rather than through the CDF (see profile.py); 0 = always through the CDF
    quadrature_below = 0.25

    def __init__(self, width: float):
        if not (width > 0 and math.isfinite(width)):
            raise ValueError(f"kernel width must be a finite number > 0, got {width!r}")
        self.width = float(width)

    @property
    def cutoff(self) -> float:
        """psi(u) = 0 for |u| > cutoff."""
        raise NotImplementedError

    def value(self, u):
        raise NotImplementedError

    def derivative(self, u):
        raise NotImplementedError

    def cdf(self, u):
        raise NotImplementedError

    def segment(self, y, y_a, y_b):
        """Exact line integral of psi(y - .) along the segment y_a -> y_b (mean over the segment).

        Broadcasts; for a segment of zero length it is the point value psi(y - y_a).
        """
        y, y_a, y_b = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (y, y_a, y_b)))
        dy = y_b - y_a
        short = np.abs(dy) < 1e-12 * self.width
        safe = np.where(short, 1.0, dy)
        out = (self.cdf(y - y_a) - self.cdf(y - y_b)) / safe
        return np.where(short, self.value(y - 0.5 * (y_a + y_b)), out)

    def gradient(self, u, spacing: float):
        """d/dy of the weight that a sub-grid node at distance u = y - node (nodes of the given
        spacing, linear deposits) has at the field point y; zero for |u| > cutoff + spacing."""
        return self.derivative(u)

    def node_value(self, u, spacing: float):
        """The weight that a sub-grid node at distance u = y - node has at the field point y.
        Smooth kernels: psi(u) (error O((h/w)^2)); a discontinuous one overrides this with psi
        averaged over the node's hat function, so that its steps are not sampled point-wise."""
        return self.value(u)

    def node_samples(self, u, spacing: float):
        """(:meth:`node_value`, :meth:`gradient`) at the same distances (a kernel may share
        their work)."""
        return self.node_value(u, spacing), self.gradient(u, spacing)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(width={self.width})"


class Gaussian(Kernel):
    """Gaussian of standard deviation w, cut at |u| = 3w and renormalised for the cut."""

    name = "gaussian"
    cut_sigmas = 3.0

    @property
    def cutoff(self) -> float:
        return self.cut_sigmas * self.width

    @property
    def _norm(self) -> float:
        # fraction of the full Gaussian's weight inside the cut
        return float(ndtr(self.cut_sigmas) - ndtr(-self.cut_sigmas))

    def value(self, u):
        u = np.asarray(u, dtype=float)
        w = self.width
        g = np.exp(-0.5 * (u / w) ** 2) / (math.sqrt(2 * math.pi) * w * self._norm)
        return np.where(np.abs(u) <= self.cutoff, g, 0.0)

    def derivative(self, u):
        u = np.asarray(u, dtype=float)
        return -u / self.width**2 * self.value(u)

    def cdf(self, u):
        u = np.clip(np.asarray(u, dtype=float) / self.width, -self.cut_sigmas, self.cut_sigmas)
        return (ndtr(u) - ndtr(-self.cut_sigmas)) / self._norm

    def _smooth(self, u):
        """The uncut Gaussian, normalised for the cut."""
        w = self.width
        return np.exp(-0.5 * (u / w) ** 2) / (math.sqrt(2 * math.pi) * w * self._norm)

    def node_value(self, u, spacing: float):
        """The smooth Gaussian times the window |u| < 3w averaged over a node's hat, B(u), over
        its integral: the steps at |u| = 3w are read through the hat (as the Heaviside's), not
        sampled point-wise. Sampled, a node within roundoff of the cut would count whole or
        not at all, a jump of psi(3w) h in a bin (2e-4 of the density at h = w/20) between
        bins that lie at the same place relative to the nodes. The integral, 1 - O(psi'(3w)
        h^2) before the division, keeps the mass exact."""
        return self.node_samples(u, spacing)[0]

    @property
    def jump(self) -> float:
        """psi just inside the cut, psi(3w-): the step the cut kernel makes at |u| = 3w."""
        return float(self.value(self.cutoff))

    def gradient(self, u, spacing: float):
        """d/du of :meth:`node_value`: the smooth part inside the window plus the two steps of
        the cut, psi(3w) (delta(u + 3w) - delta(u - 3w)), read through the node's hat. Without
        the steps gradients of smooth fields would read 6 psi(3w) w ~ 2.7 % low."""
        return self.node_samples(u, spacing)[1]

    def node_samples(self, u, spacing: float):
        u = np.asarray(u, dtype=float)
        c, w = self.cutoff, self.width
        box = _hat_cdf(u + c, spacing) - _hat_cdf(u - c, spacing)
        edges = _hat(u + c, spacing) - _hat(u - c, spacing)
        smooth = self._smooth(u) / _hat_window_mass(self.cut_sigmas, spacing / self.width)
        return smooth * box, smooth * (-u / w**2 * box + edges)


HAT_GAUSS_POINTS = 20


@functools.lru_cache(maxsize=64)
def _hat_window_mass(cut_sigmas: float, ratio: float) -> float:
    """Integral over u of the Gaussian (unit width, normalised for the cut at ``cut_sigmas``)
    times the window |u| < cut_sigmas averaged over a hat of half-width ``ratio``: the integral
    over t in [-1, 1] of (1 - |t|) (Phi(c - t r) - Phi(-c - t r)) / (Phi(c) - Phi(-c)).

    The integrand is even in t and smooth on [0, 1]: twice the integral over [0, 1] by
    ``HAT_GAUSS_POINTS``-point Gauss-Legendre (within 1e-15 of adaptive quadrature for ratio
    <= 2; tests/test_coarsegrain.py)."""
    c, r = cut_sigmas, ratio
    norm = float(ndtr(c) - ndtr(-c))
    x, w = np.polynomial.legendre.leggauss(HAT_GAUSS_POINTS)
    t, w = 0.5 * (x + 1.0), 0.5 * w  # on [0, 1]
    val = 2.0 * float(np.sum(w * (1.0 - t) * (ndtr(c - t * r) - ndtr(-c - t * r))))
    return val / norm


class Lucy(Kernel):
    """Lucy polynomial psi = 5/(4w) (1 + 3r)(1 - r)^3, r = |u|/w <= 1 (C2-smooth, support w)."""

    name = "lucy"

    @property
    def cutoff(self) -> float:
        return self.width

    def value(self, u):
        r = np.minimum(np.abs(np.asarray(u, dtype=float)) / self.width, 1.0)
        return 1.25 / self.width * (1 + 3 * r) * (1 - r) ** 3

    def derivative(self, u):
        u = np.asarray(u, dtype=float)
        r = np.minimum(np.abs(u) / self.width, 1.0)
        return -15.0 / self.width**2 * np.sign(u) * r * (1 - r) ** 2

    def cdf(self, u):
        u = np.asarray(u, dtype=float)
        r = np.minimum(np.abs(u) / self.width, 1.0)
        # integral_0^r (1 + 3t)(1 - t)^3 dt = r - 2r^3 + 2r^4 - 3r^5/5  (= 2/5 at r = 1)
        half = 1.25 * (r - 2 * r**3 + 2 * r**4 - 0.6 * r**5)
        return 0.5 + np.sign(u) * half


class Heaviside(Kernel):
    """Plain bin: psi = 1/(2w) for |u| < w."""

    name = "heaviside"
    quadrature_below = 0.0  # discontinuous: always integrate segments through the (exact) CDF

    @property
    def cutoff(self) -> float:
        return self.width

    def value(self, u):
        u = np.asarray(u, dtype=float)
        return np.where(np.abs(u) < self.width, 0.5 / self.width, 0.0)

    def derivative(self, u):
        # delta functions at the edges; gradients use gradient() instead
        return np.zeros_like(np.asarray(u, dtype=float))

    def cdf(self, u):
        return np.clip((np.asarray(u, dtype=float) + self.width) / (2 * self.width), 0.0, 1.0)

    def node_value(self, u, spacing):
        """The box averaged over a node's hat function (unit integral, half-width h): the box
        convolved with the hat, (T(u + w) - T(u - w)) / (2w) with T the hat's CDF. Point sampling
        would count the nodes at |u| = w in or out whole and bias bins by up to h/w."""
        u = np.asarray(u, dtype=float)
        return (_hat_cdf(u + self.width, spacing) - _hat_cdf(u - self.width, spacing)) / (
            2 * self.width)

    def gradient(self, u, spacing):
        """Gradient of a bin count: (density at y + w - density at y - w) / (2w), where the density
        of node deposits is read by linear interpolation (the bin-edge finite difference)."""
        u = np.asarray(u, dtype=float)
        return (_hat(u + self.width, spacing) - _hat(u - self.width, spacing)) / (2 * self.width)


def _hat(x, spacing: float):
    """A node's hat function (half-width ``spacing``, unit area) at x."""
    return np.maximum(0.0, 1.0 - np.abs(np.asarray(x, dtype=float)) / spacing) / spacing


def _hat_cdf(x, spacing: float):
    """Integral from -inf to x of a node's hat function (half-width ``spacing``, unit area)."""
    x = np.clip(np.asarray(x, dtype=float) / spacing, -1.0, 1.0)
    return np.where(x < 0, 0.5 * (1 + x) ** 2, 1 - 0.5 * (1 - x) ** 2)


KERNELS: dict[str, type[Kernel]] = {k.name: k for k in (Gaussian, Lucy, Heaviside)}


def make_kernel(name: str, width: float) -> Kernel:
    """The kernel called ``name`` (one of :data:`KERNELS`) of the given width."""
    if name not in KERNELS:
        raise ValueError(f"unknown kernel {name!r}: allowed {', '.join(KERNELS)}")
    return KERNELS[name](width)
