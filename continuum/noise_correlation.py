"""Correlation of a field table's sampling noise between bins, from its coarse-graining kernel.

A coarse-grained field is a kernel average f(x) = int K(x - x') s(x') dx' of a microscopic
signal s whose sampling noise is (close to) white on the scale of the kernel. Its noise is then
correlated between bins at distance D as the kernel's normalised autocorrelation

    R(D) = int K(u) K(u + D) du / int K(u)^2 du,

Gaussian kernel of standard deviation w: R(D) = exp(-D^2 / (4 w^2)); Lucy and Heaviside
(``width`` = half the support, docs/contracts.md): R computed numerically (Heaviside: the
triangle 1 - |D| / (2 w)).

The shear rate of a table is correlated with its velocity according to how it was made
(``noise_model``):

* ``kernel_derivative`` (``python -m coarsegrain``: gamma_dot = |dv/dq| from the kernel's
  derivative of the same sums, each time block's rate the derivative of the block's v, so the
  rate's noise is the derivative of v's): with n(x) the unit noise of v (correlation R),
  delta gamma_dot = s (n' - n / r) (s the sign of the rate; annular shear rate r d(v/r)/dr, the
  n / r term absent in Cartesian coordinates), hence cov(n_k, n'_l) = -R'(x_k - x_l),
  cov(n'_k, n'_l) = -R''(x_k - x_l): v and the rate are correlated (zero at D = 0, largest,
  e^(-1/2) for the Gaussian, at D = sqrt(2) w) and the rate's own correlation,
  (1 - D^2 / (2 w^2)) exp(-D^2 / (4 w^2)) for the Gaussian, integrates to zero. Needs a
  kernel with a finite R''(0) (Gaussian, Lucy); for the Heaviside kernel the rate's noise is
  taken as correlated like v's (R) and independent of it (``fallback`` in the description).
* ``independent_fields`` (continuum.calibration_synthetic: each field gets its own
  kernel-smoothed noise): every field correlated as R, the fields independent.

The noise is taken as stationary in units of each bin's own error (the correlation of the
error-weighted residuals): bins' errors that vary along the profile change the correlation only
through that variation, neglected here.
"""

from __future__ import annotations

import math

import numpy as np

from continuum.field_profiles import pooled_errors

KERNELS = ("gaussian", "lucy", "heaviside")
NOISE_MODELS = ("kernel_derivative", "independent_fields")


def _lucy(u: np.ndarray) -> np.ndarray:
    r = np.minimum(np.abs(u), 1.0)
    return (1 + 3 * r) * (1 - r) ** 3


class Autocorrelation:
    """R(D), R'(D), R''(D) of a kernel of the given width (module docstring)."""

    def __init__(self, kernel: str, width: float):
        if kernel not in KERNELS:
            raise ValueError(f"kernel {kernel!r}: the noise correlation knows "
                             f"{', '.join(KERNELS)}")
        if not (width > 0 and math.isfinite(width)):
            raise ValueError(f"kernel width must be a finite number > 0, got {width!r}")
        self.kernel, self.width = kernel, float(width)
        self.smooth = kernel != "heaviside"  # R''(0) finite
        if kernel == "lucy":  # numerical autocorrelation on a fine grid (support |D| < 2 w)
            h = 1.0 / 400.0
            u = np.arange(-1.0, 1.0 + h / 2, h)
            k = _lucy(u)
            full = np.correlate(k, k, mode="full") * h
            lags = (np.arange(full.size) - (k.size - 1)) * h
            self._lags = lags * self.width
            self._r = full / full[k.size - 1]
            self._r1 = np.gradient(self._r, self._lags)
            self._r2 = np.gradient(self._r1, self._lags)

    def values(self, D: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        D = np.asarray(D, float)
        w = self.width
        if self.kernel == "gaussian":
            r = np.exp(-(D**2) / (4 * w**2))
            return r, -D / (2 * w**2) * r, (D**2 / (4 * w**4) - 1 / (2 * w**2)) * r
        if self.kernel == "heaviside":
            r = np.maximum(0.0, 1.0 - np.abs(D) / (2 * w))
            return r, np.where(np.abs(D) < 2 * w, -np.sign(D) / (2 * w), 0.0), np.zeros_like(D)
        interp = [np.interp(D, self._lags, f, left=0.0, right=0.0)
                  for f in (self._r, self._r1, self._r2)]
        return interp[0], interp[1], interp[2]


def velocity_rate_correlation(x: np.ndarray, kernel: str, width: float, noise_model: str,
                              rate_sign: np.ndarray | None = None, polar: bool = False
                              ) -> tuple[np.ndarray, str]:
    """(correlation matrix of the noise of [v at x; gamma_dot at x], 2n x 2n; a description)
    for a field table's bins ``x`` (module docstring). ``rate_sign``: the sign of the signed
    rate (dv/dq; annular r d(v/r)/dr) at each bin (default +1); ``polar``: x is the radius."""
    if noise_model not in NOISE_MODELS:
        raise ValueError(f"noise model {noise_model!r}: must be one of "
                         f"{', '.join(NOISE_MODELS)}")
    x = np.asarray(x, float)
    auto = Autocorrelation(kernel, width)
    D = x[:, None] - x[None, :]
    r, r1, r2 = auto.values(D)
    n = x.size
    if noise_model == "independent_fields" or not auto.smooth:
        corr = np.zeros((2 * n, 2 * n))
        corr[:n, :n] = corr[n:, n:] = r
        what = (f"{kernel} kernel autocorrelation (w = {width:g}); v and gamma_dot independent")
        if noise_model == "kernel_derivative":
            what += (" (fallback: the Heaviside kernel's R''(0) is infinite, the derivative "
                     "structure of the rate's noise is not modelled)")
        return corr, what
    s = np.ones(n) if rate_sign is None else np.where(np.asarray(rate_sign) < 0, -1.0, 1.0)
    inv_r = 1.0 / x if polar else np.zeros(n)
    cov_vv = r
    # cov(n_k, s_l (n'_l - n_l / r_l)) = s_l (-R'(D_kl) - R(D_kl) / r_l)
    cov_vg = (-r1 - r * inv_r[None, :]) * s[None, :]
    # cov(n'_k - n_k/r_k, n'_l - n_l/r_l) = -R'' - R'/r_l + R'/r_k + R/(r_k r_l)
    cov_gg = (-r2 - r1 * inv_r[None, :] + r1 * inv_r[:, None]
              + r * inv_r[:, None] * inv_r[None, :]) * s[:, None] * s[None, :]
    cov = np.block([[cov_vv, cov_vg], [cov_vg.T, cov_gg]])
    sd = np.sqrt(np.diag(cov))
    corr = cov / sd[:, None] / sd[None, :]
    what = (f"{kernel} kernel autocorrelation (w = {width:g}); gamma_dot's noise the "
            "derivative of v's" + (" (r d(v/r)/dr)" if polar else ""))
    return corr, what


def pooled_block_covariance(deviations, valid: np.ndarray, x: np.ndarray, max_lag: float
                            ) -> np.ndarray | None:
    """Full-rank covariance of a table's means from its time blocks: each bin's own block
    variance, the correlations pooled along the profile by lag.

    ``deviations``: F arrays (nb, n), each block's value of a field less the blocks' mean (zero
    at bins that are not ``valid``); ``x`` the bins (uniformly spaced); ``max_lag`` the largest
    distance at which bins are correlated (beyond it: 0), also the half-width over which the
    variances that standardise the deviations are pooled. Returns the (F n, F n) covariance of
    the fields' means, fields in the order given, or None where the bins are not uniform.

    The blocks' own covariance sum_b dF_b dF_b^T / (nb (nb - 1)) is unbiased but has rank
    nb - 1 per table: noise drawn from it spans nb - 1 directions only. A statistic that is
    linear in the noise does not mind; one that is not (a fit whose points are selected by
    their significance, as the direct extraction's) spreads less over those few directions
    than over the real noise (docs/calibration.md, Uncertainty). Here the variances stay each
    bin's own, s_k^2 = sum_b dF_b(k)^2 / (nb (nb - 1)), and the correlation of fields F, G at
    lag m bins is pooled over all the bin pairs of the profile (the noise taken as stationary
    in units of each bin's error, as the kernel model takes it), from the deviations in units
    of the pooled block sd (sigma_k^2 the mean block variance over |x_l - x_k| <= max_lag):

        c_FG(m) = sum_k sum_b (dF_b(k) / sigma_F,k) (dG_b(k + m) / sigma_G,l) / ((nb - 1) n_m),
        rho_FG(m) = c_FG(m) / sqrt(c_FF(0) c_GG(0)),

    n_m the valid pairs at lag m: a ratio of pooled covariances, nearly unbiased (an average of
    each pair's sample correlation is biased low by ~ rho (1 - rho^2) / (2 (nb - 1)), 4 % of
    0.78 at 6 blocks). C_FG(k, l) = s_F(k) s_G(l) rho_FG(l - k) for |x_l - x_k| <= max_lag.
    The pooled estimate is not exactly positive definite: its negative eigenvalues are set to
    zero, which raises the diagonal, and the bins' own variances are then restored by scaling
    rows and columns (D C D stays positive semi-definite). That repair lowers the correlations
    a little: 6 blocks of two fields on 80 bins, correlated as exp(-D^2 / 4 w^2) and -0.6 with
    each other, give 0.72 for 0.78 at D = w, 0.32 for 0.37 at 2 w, -0.57 for -0.6 (0.76 at w
    before the repair; tests/test_calibration_nonlocal.py)."""
    devs = [np.asarray(d, float) for d in deviations]
    nb, n = devs[0].shape
    step = np.diff(x)
    if n < 2 or nb < 2 or not np.allclose(step, step[0], rtol=1e-6, atol=0.0):
        return None
    lags = int(min(n - 1, math.floor(max_lag / step[0] + 1e-9)))
    units, scale, usable = [], [], []
    for d in devs:
        var = (d**2).sum(axis=0) / (nb - 1)
        ok = valid & (var > 0)
        pooled = pooled_errors(x, {"sd": np.where(ok, np.sqrt(var), np.nan)}, max_lag,
                               half_window=1.0)["sd"]
        ok &= pooled > 0
        units.append(np.where(ok, d / np.where(ok, pooled, 1.0), 0.0))
        scale.append(np.where(ok, np.sqrt(var / nb), 0.0))
        usable.append(ok)

    def pooled_product(a: int, b: int, m: int) -> float:
        k = np.arange(max(0, -m), min(n, n - m))
        pairs = usable[a][k] & usable[b][k + m]
        if not pairs.any():
            return 0.0
        return float((units[a][:, k[pairs]] * units[b][:, k[pairs] + m]).sum()
                     / ((nb - 1) * pairs.sum()))

    zero_lag = [pooled_product(a, a, 0) for a in range(len(devs))]
    offset = np.subtract.outer(np.arange(n), np.arange(n))  # k - l
    near_lag = np.abs(offset) <= lags
    size = len(devs)
    cov = np.zeros((size * n, size * n))
    for a in range(size):
        for b in range(a, size):  # rho_GF(m) = rho_FG(-m): the block (b, a) is (a, b)^T
            norm = math.sqrt(zero_lag[a] * zero_lag[b])
            rho = np.array([pooled_product(a, b, m) / norm if norm > 0 else 0.0
                            for m in range(-lags, lags + 1)])  # rho[m + lags], m = l - k
            block = np.where(near_lag, rho[np.clip(-offset, -lags, lags) + lags], 0.0)
            cov[a * n:(a + 1) * n, b * n:(b + 1) * n] = scale[a][:, None] * block * scale[b]
            cov[b * n:(b + 1) * n, a * n:(a + 1) * n] = cov[a * n:(a + 1) * n,
                                                            b * n:(b + 1) * n].T
    lam, vec = np.linalg.eigh(cov)
    clipped = (vec * np.clip(lam, 0.0, None)) @ vec.T
    target, got = np.diag(cov), np.diag(clipped)
    ratio = np.sqrt(np.divide(target, got, out=np.zeros_like(got), where=got > 0))
    return ratio[:, None] * clipped * ratio[None, :]


def effective_dof(variances, dofs) -> float:
    """Welch-Satterthwaite degrees of freedom of a variance sum_c v_c whose parts are
    estimated with dof_c degrees of freedom each (a case's time-block covariance from nb
    blocks: nb - 1; a part taken as known, the kernel model's: inf):

        dof = (sum_c v_c)^2 / sum_c (v_c^2 / dof_c),

    the dof of the scaled chi^2 that matches the sum's first two moments. inf when every
    part is known (or the sum is 0)."""
    total = float(sum(variances))
    spread = sum(v * v / d for v, d in zip(variances, dofs, strict=True)
                 if math.isfinite(d) and d > 0)
    if total <= 0 or spread <= 0:
        return math.inf
    return total * total / spread


def interval_95(value: float, error: float, dof: float) -> list[float]:
    """The 95 % interval value +- t error of an estimate whose error has ``dof`` degrees of
    freedom (Student's t quantile t_0.975(dof); 1.96 for a known error): with errors from a
    few time blocks per run a +-2 sigma interval covers less than 95 % (16 blocks: 93.6 %,
    6 blocks: 90 %; docs/calibration.md, Uncertainty)."""
    if not math.isfinite(error):
        return [-math.inf, math.inf]
    from scipy.stats import norm, t  # here: scipy.stats takes a while to import

    factor = float(norm.ppf(0.975)) if not math.isfinite(dof) else float(t.ppf(0.975, dof))
    return [value - factor * error, value + factor * error]


def error_with_known_part(value: float, statistical_var: float, known_var: float,
                          dof_statistical: float) -> tuple[float, float, list[float]]:
    """(error, dof, interval_95) of an estimate whose variance is a statistical part with
    ``dof_statistical`` degrees of freedom plus a part taken as known (the held local law's):
    error = sqrt(statistical + known), dof by :func:`effective_dof` (the known part adds
    variance, no scatter). A non-finite statistical part gives (inf, inf, (-inf, inf))."""
    if not math.isfinite(statistical_var):
        return math.inf, math.inf, [-math.inf, math.inf]
    error = math.sqrt(statistical_var + known_var)
    dof = effective_dof([statistical_var, known_var], [dof_statistical, math.inf])
    return error, dof, interval_95(value, error, dof)
