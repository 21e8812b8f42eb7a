"""A bracketed scalar root finder (Brent's method), in plain Python: the steady solver's root finds
(the wall stress ratio of velocity control, the vertical chute's plane of zero shear stress, the
stopping height) call it a few tens of times at most, each call a full solve, so the loop's own
cost is nothing beside theirs, and the command line need not import ``scipy.optimize`` (0.5 s).

Brent's method (R. P. Brent, *Algorithms for Minimization without Derivatives*, 1973, ch. 4; the
``zeroin`` of Forsythe, Malcolm and Moler) keeps a bracket [b, c] with f(b) f(c) <= 0 and |f(b)| <=
|f(c)|; b is the best estimate, a the previous one. Each step tries inverse quadratic interpolation
through (a, b, c) (the secant through a and b when a = c), and takes it only if it falls inside the
bracket's three quarters next to b and is less than half the step before last; otherwise it
bisects. A step is never shorter than the tolerance delta = (xtol + rtol |b|) / 2, and the method
stops when the bracket's half-width |c - b| / 2 is at most delta: the root is then within 2 delta
of b. It converges superlinearly on smooth functions and never slower than bisection by more than a
small factor. The tolerances mean what they mean in ``scipy.optimize.brentq`` (same xtol, rtol),
whose roots it matches to within that tolerance (tests/test_continuum_steady.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable

EPS = 2.220446049250313e-16  # double precision's machine epsilon
RTOL_MIN = 4 * EPS  # the smallest relative tolerance that is not below round-off


class RootError(ValueError):
    """The bracket does not bracket a root, or the method did not converge."""


def brent(f: Callable[[float], float], low: float, high: float, xtol: float = 2e-12,
          rtol: float = RTOL_MIN, maxiter: int = 100) -> tuple[float, int]:
    """A root of ``f`` in [low, high] (f(low), f(high) of opposite signs or zero) to within
    ``xtol + rtol |root|``; returns (root, evaluations of f)."""
    if not (xtol > 0 and rtol >= RTOL_MIN and maxiter >= 1):
        raise ValueError(f"brent: xtol = {xtol!r} (> 0), rtol = {rtol!r} (>= {RTOL_MIN!r}), "
                         f"maxiter = {maxiter!r} (>= 1)")
    a, b = float(low), float(high)
    fa, fb = float(f(a)), float(f(b))
    calls = 2
    if math.isnan(fa) or math.isnan(fb):
        raise RootError(f"brent: f({a!r}) = {fa!r}, f({b!r}) = {fb!r}: not a number")
    if fa == 0.0:
        return a, calls
    if fb == 0.0:
        return b, calls
    if (fa > 0.0) == (fb > 0.0):
        raise RootError(f"brent: f({a!r}) = {fa!r} and f({b!r}) = {fb!r} have the same sign: "
                        "no root bracketed")
    c, fc = a, fa
    step = before = b - a  # the last step and the one before it
    for _ in range(maxiter):
        if (fb > 0.0) == (fc > 0.0):  # the root is between a and b: a becomes the far end
            c, fc = a, fa
            step = before = b - a
        if abs(fc) < abs(fb):  # b the better estimate
            a, b, c = b, c, b
            fa, fb, fc = fb, fc, fb
        delta = 0.5 * (xtol + rtol * abs(b))
        half = 0.5 * (c - b)
        if fb == 0.0 or abs(half) <= delta:
            return b, calls
        if abs(before) >= delta and abs(fa) > abs(fb):
            s = fb / fa
            if a == c:  # two points: secant
                p, q = 2.0 * half * s, 1.0 - s
            else:  # three points: inverse quadratic interpolation
                q, r = fa / fc, fb / fc
                p = s * (2.0 * half * q * (q - r) - (b - a) * (r - 1.0))
                q = (q - 1.0) * (r - 1.0) * (s - 1.0)
            if p > 0.0:
                q = -q
            else:
                p = -p
            if 2.0 * p < min(3.0 * half * q - abs(delta * q), abs(before * q)):
                before, step = step, p / q  # the interpolation is accepted
            else:
                before = step = half
        else:
            before = step = half
        a, fa = b, fb
        b += step if abs(step) > delta else math.copysign(delta, half)
        fb = float(f(b))
        calls += 1
        if math.isnan(fb):
            raise RootError(f"brent: f({b!r}) is not a number")
    raise RootError(f"brent: no convergence in {maxiter} iterations (last estimate {b!r})")
