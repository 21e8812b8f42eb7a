"""Vertical chute: walls at x = -W/2 and x = +W/2 pressing with `pressure`; flow along gravity (y).

Momentum balance along y: d tau_xy/dx = phi rho_s g, so the signed shear stress is
tau_xy = phi rho_s g (x - x0), zero on the plane x = x0, and with p = pressure uniform
mu = phi rho_s g |x - x0| / P (largest at the walls). x0 is not fixed by momentum balance alone:
it is set by no slip at *both* walls. v is integrated from the left wall,
v(x) = int_{-W/2}^x sign(x0 - x') gamma_dot dx' (= phi rho_s g (x0 - x') g / P, a smooth integrand),
and x0 is the root of v(W/2) = 0 (:meth:`VerticalChute.balance`, Brent's method).

* Equal fluidity conditions at the two walls: x0 = 0 by mirror symmetry, used exactly (no root
  find); v is then integrated from each wall towards the centre, so it is exactly 0 at both walls.
* Unequal conditions: x0 from the root find (:func:`continuum.roots.brent`, xtol 1e-13 W); the
  solver reports ``zero_stress_plane`` (x0), ``wall_mu_left``/``wall_mu_right`` and the residual
  ``right_wall_velocity_relative`` = v(W/2) / max |v|.
"""

from __future__ import annotations

import numpy as np

from continuum.geometries.base import FlowGeometry, StressField
from continuum.operators import cumulative_trapezoid, uniform_grid
from continuum.roots import RTOL_MIN, brent
from granular_case.case import CaseError


class VerticalChute(FlowGeometry):
    name = "vertical_chute"
    wall_driven = False

    def __init__(self, case, material):
        super().__init__(case, material)
        self.x0 = 0.0  # plane of zero shear stress
        self.balance_info: dict = {"zero_stress_plane": 0.0,
                                   "zero_stress_plane_method": "mirror symmetry (equal walls)"}

    @property
    def symmetric(self) -> bool:
        bc = self.case["fluidity_bc"]
        return bc["left"] == bc["right"]

    def half_width(self) -> float:
        return 0.5 * float(self.domain["W"])

    def slope(self) -> float:
        """d mu / d|x - x0| = phi rho_s g / P (1/length)."""
        weight = self.require_phi() * self.material.rho_s * float(self.loading["gravity"])
        return weight / float(self.loading["pressure"])

    def coordinates(self, nodes):
        half = self.half_width()
        return uniform_grid(-half, half, nodes)

    def wall_mu(self) -> float:
        """Stress ratio at the walls of the symmetric flow (x0 = 0)."""
        return self.slope() * self.half_width()

    def stress(self, x, wall_mu=None):
        mu = self.slope() * np.abs(x - self.x0)
        return StressField(mu=mu, p=np.full_like(x, float(self.loading["pressure"])))

    def velocity(self, x, shear_rate):
        if self.x0 == 0.0 and self.symmetric:
            from_left = cumulative_trapezoid(x, shear_rate)
            from_right = cumulative_trapezoid(x[::-1], shear_rate[::-1])[::-1] * -1.0
            return np.where(x <= 0.0, from_left, from_right) + 0.0  # (+ 0.0: no -0)
        return cumulative_trapezoid(x, np.sign(self.x0 - x) * shear_rate) + 0.0

    def balance(self, x, shear_rate_of, force: bool = False) -> float:
        """Set x0 so that v = 0 at both walls; ``shear_rate_of(stress)`` gives gamma_dot >= 0.

        Equal wall conditions give x0 = 0 by symmetry (the root find is skipped unless
        ``force``). Returns x0.
        """
        if self.symmetric and not force:
            self.x0 = 0.0
            return 0.0
        half, slope = self.half_width(), self.slope()
        low, high = -half, half
        mu_max = self.material.law.mu_max()
        if np.isfinite(mu_max):  # Jop: both walls must stay below mu_2
            reach = (1.0 - 1e-9) * mu_max / slope  # largest admissible |x - x0| at a wall
            low, high = max(low, half - reach), min(high, reach - half)
            if not low < high:
                raise CaseError(
                    f"case '{self.case['name']}': {self.drive_description()} >= "
                    f"material.mu_2 = {mu_max}: Jop's law has no steady flow (accelerating)")

        def right_wall_speed(x0: float) -> float:
            self.x0 = float(x0)
            stress = self.stress(x)
            return float(self.velocity(x, shear_rate_of(stress))[-1])

        f_low, f_high = right_wall_speed(low), right_wall_speed(high)
        if f_low == 0.0 and f_high == 0.0:  # static at either extreme: nothing to balance
            self.x0 = 0.0
            method = "none (no flow)"
        elif f_low * f_high > 0.0:
            bc = self.case["fluidity_bc"]
            raise CaseError(
                f"case '{self.case['name']}': fluidity_bc.left = {bc['left']!r}, "
                f"fluidity_bc.right = {bc['right']!r}: no plane of zero shear stress gives "
                "no slip at both walls")
        else:
            self.x0, _ = brent(right_wall_speed, low, high, xtol=1e-13 * (high - low),
                               rtol=RTOL_MIN, maxiter=200)
            method = "Brent's method on v(W/2) = 0 (v integrated from the left wall)"
        rate = shear_rate_of(self.stress(x))
        v = self.velocity(x, rate)
        scale = float(np.max(np.abs(v)))
        self.balance_info = {
            "zero_stress_plane": self.x0, "zero_stress_plane_method": method,
            "right_wall_velocity_relative": float(v[-1]) / scale if scale > 0 else 0.0,
        }
        return self.x0

    def wall_report(self, wall_mu=None):
        slope, half, pressure = self.slope(), self.half_width(), float(self.loading["pressure"])
        left, right = slope * (self.x0 + half), slope * (half - self.x0)
        mu_w = max(left, right)
        return {"wall_mu": mu_w, "wall_shear_stress": mu_w * pressure,
                "wall_mu_left": left, "wall_mu_right": right, **self.balance_info}

    def drive_description(self):
        return ("wall stress ratio material.phi rho_s loading.gravity domain.W / "
                f"(2 loading.pressure) = {self.wall_mu():.6g}")
