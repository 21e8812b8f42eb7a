"""Coarse-graining a real tiny plane-shear DEM run (fixture ``tiny_plane_shear_run``, conftest.py).

Momentum balance in steady plane shear without gravity: d sigma_xy/dy = 0 and d sigma_yy/dy = 0,
so both are uniform across the gap, and sigma_yy equals the pressure imposed on the top wall.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from coarsegrain.kernels import make_kernel
from coarsegrain.pipeline import coarse_grain
from continuum.case import load_case

pytestmark = pytest.mark.dem


@pytest.fixture(scope="module")
def fields(tiny_plane_shear_run):
    case = load_case(tiny_plane_shear_run / "case.yaml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        table, meta = coarse_grain([tiny_plane_shear_run], case, kernel="gaussian", width=1.0)
    return table, meta, case


def _interior(table, meta):
    h = meta["geometry_measured"]["H"]
    return table[(table["y"] > 3.0) & (table["y"] < h - 3.0)]


@pytest.fixture(scope="module")
def long_fields(long_plane_shear_run):
    case = load_case(long_plane_shear_run / "case.yaml")
    table, meta = coarse_grain([long_plane_shear_run], case, kernel="gaussian", width=1.0)
    manifest = json.loads((long_plane_shear_run / "manifest.json").read_text())
    return table, meta, case, manifest


def test_normal_and_shear_stress_uniform_and_equal_to_imposed_pressure(long_fields):
    """Strain 12, ~330 frames in the window: sigma_yy is known to a few % per bin, so this is a
    few-% check of the contact line integral + kinetic stress against the imposed load."""
    table, meta, case, manifest = long_fields
    inner = _interior(table, meta)
    assert len(inner) >= 4
    pressure = case["loading"]["pressure"]
    syy, err = inner["syy"].to_numpy(), inner["syy_err"].to_numpy()
    assert np.nanmax(err) < 0.04 * pressure  # the statistics make this a few-% test
    # uniform: each bin within 3 standard errors (+1 % for the kernel's sub-grid error) of the mean
    assert np.all(np.abs(syy - syy.mean()) < 3 * err + 0.01 * pressure)
    # equal to the imposed pressure: the gap mean within 3 % (3 errors of a bin, bins correlated)
    assert syy.mean() == pytest.approx(pressure, abs=max(0.03 * pressure, 3 * np.nanmax(err)))
    sxy, sxy_err = inner["sxy"].to_numpy(), inner["sxy_err"].to_numpy()
    assert np.all(np.abs(sxy - sxy.mean()) < 3 * sxy_err + 0.01 * pressure)
    # the same shear stress as the top wall feels (manifest: time mean of the wall force / L)
    tau_wall = manifest["measured"]["shear_stress_top"]
    assert -sxy.mean() == pytest.approx(tau_wall, abs=3 * np.nanmax(sxy_err) + 0.01 * pressure)
    # compressive-positive convention: sigma_xy = -eta dv/dy, so negative with the top wall at +V
    assert np.mean(sxy) < 0
    assert np.all((inner["mu"] > 0.2) & (inner["mu"] < 0.6))  # mu(I) of frictional disks


def test_contact_line_integral_equals_virial_binning_in_interior(fields):
    table, meta, _ = fields
    if "syy_virial" not in table:
        pytest.skip("run has no per-atom virial columns")
    inner = _interior(table, meta)
    for comp in ("sxx", "syy"):
        a, b = inner[comp].to_numpy(), inner[f"{comp}_virial"].to_numpy()
        assert np.allclose(a, b, rtol=0.03, atol=3 * np.nanmax(inner[f"{comp}_err"])), comp
    # the virial keeps d_x f_y (LAMMPS ev_tally_xyz), the contact sum f_a d_b: compare syx
    a, b = inner["syx"].to_numpy(), inner["sxy_virial"].to_numpy()
    assert np.allclose(a, b, rtol=0.05, atol=0.03 * np.mean(inner["syy"]))


def test_mass_and_geometry_consistent(fields):
    table, meta, case = fields
    h = meta["geometry_measured"]["H"]
    assert h == pytest.approx(case["domain"]["H"], rel=0.2)
    v = meta["geometry_measured"]["wall_velocity"]
    assert v == pytest.approx(case["loading"]["wall_velocity"], rel=1e-6)
    inner = _interior(table, meta)
    assert np.all((inner["phi"] > 0.6) & (inner["phi"] < 0.9))  # dense disk packing


@pytest.fixture(scope="module")
def near_wall_tables(long_plane_shear_run):
    case = load_case(long_plane_shear_run / "case.yaml")
    out = {}
    for width in (0.25, 1.0):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # few blocks: errors only indicative here
            out[width] = coarse_grain([long_plane_shear_run], case, kernel="gaussian",
                                      width=width, bins=96)
    return out, case


# w = 0.25 (narrower than a grain): the virial's layering error is systematic and large; w = 1:
# both are smooth and the virial's extra wall-row error (half of each wall contact lumped on the
# wall centre line) is comparable to the window's noise (1.2-1.6x the line integral's error over
# realisations): only "not worse" is asserted there
@pytest.mark.parametrize("width, factor", [(0.25, 4.0), (1.0, 1.0)])
def test_line_integral_beats_virial_binning_near_walls(near_wall_tables, width, factor):
    """Momentum balance (no gravity): the time-mean sigma_yy is P at every y in (0, H), so the
    coarse-grained field is P (C(y) - C(y - H)) exactly (the stress lives between the wall
    centre lines; C = the kernel's CDF). The line integral follows this up to the wall layer;
    per-atom virial binning lumps each contact's f d at the two grain centres and shows the
    grain layering (wall row at y = 0, first layer at y ~ 1, ...). docs/coarsegrain.md quotes
    these numbers (long run, 334 frames)."""
    tables, case = near_wall_tables
    table, meta = tables[width]
    pressure = case["loading"]["pressure"]
    h = meta["geometry_measured"]["H"]
    y = table["y"].to_numpy()
    kern = make_kernel("gaussian", width)
    ref = pressure * (kern.cdf(y) - kern.cdf(y - h))
    near = np.minimum(y, h - y) <= 2.0  # bins within 2 d of the wall-grain centre lines
    line = np.abs(table["syy"].to_numpy() - ref)[near]
    virial = np.abs(table["syy_virial"].to_numpy() - ref)[near]
    print(f"\nw = {width}: {near.sum()} bins within 2 d of the walls: mean |syy - P_w| "
          f"line integral {line.mean():.4f}, virial binning {virial.mean():.4f} (max "
          f"{line.max():.4f} vs {virial.max():.4f})")
    # line integral: within the statistics of the window (a few % of P) up to the wall row
    assert line.mean() < 0.04 * pressure and line.max() < 0.08 * pressure
    assert virial.mean() > factor * line.mean()
    if width < 0.5:  # a kernel narrower than a grain resolves the layering of the virial
        assert virial.max() > 0.3 * pressure


def test_grain_spin_follows_vorticity_in_the_bulk(long_fields):
    """In steady simple shear the grains' mean spin is close to the vorticity -1/2 dv_x/dy in
    the bulk (a known DEM result; layering and wall slip change it near the walls)."""
    table, meta, _, _ = long_fields
    inner = _interior(table, meta)
    vort, spin = inner["vorticity"].to_numpy(), inner["spin"].to_numpy()
    # definition: omega_z = 1/2 (dv_y/dx - dv_x/dy) = -1/2 dv_x/dy in the 1D profile
    assert np.allclose(vort, -0.5 * inner["dv_dy"].to_numpy(), rtol=1e-12)
    assert np.all(vort < 0)  # top wall moves +x: clockwise rotation
    ratio = spin.mean() / vort.mean()
    print(f"\nbulk (3 d from the walls): mean spin {spin.mean():.4f}, vorticity {vort.mean():.4f}, "
          f"spin/vorticity {ratio:.3f}")
    assert 0.5 < ratio < 1.5
