"""Coarse-graining on synthetic particles: fields equal exact kernel sums; readers; errors."""

from __future__ import annotations

import gzip
import json
import os
import subprocess
import sys
import threading
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

from coarsegrain.averaging import BlockSums, integrated_autocorrelation_time
from coarsegrain.cli import main
from coarsegrain.geometry import profile_geometry
from coarsegrain.kernels import KERNELS, make_kernel
from coarsegrain.profile import ProfileAccumulator, exact_point_sum
from coarsegrain.readers import DumpError, Frame, iter_dump, iter_run_frames, run_frames

ROOT = Path(__file__).resolve().parents[1]

ATOM_COLS = ("id type radius mass x y z vx vy vz omegax omegay omegaz "
             "vxx vyy vzz vxy vxz vyz").split()
CONTACT_COLS = "id1 id2 dx dy dz fx fy fz".split()
PLANE = profile_geometry("plane_shear")
pytestmark = pytest.mark.filterwarnings("ignore:averaging window")


def atoms_frame(y, vx=None, vy=None, mass=None, radius=None, types=None, lx=10.0, step=0,
                x=None):
    n = len(y)
    data = np.zeros((n, len(ATOM_COLS)))
    rng = np.random.default_rng(1)
    data[:, 0] = np.arange(1, n + 1)
    data[:, 1] = 1 if types is None else types
    data[:, 2] = 0.5 if radius is None else radius
    data[:, 3] = np.pi / 4 if mass is None else mass
    data[:, 4] = rng.uniform(0, lx, n) if x is None else x
    data[:, 5] = y
    data[:, 7] = 0 if vx is None else vx
    data[:, 8] = 0 if vy is None else vy
    box = np.array([[0, lx], [min(y.min(), 0) - 1, y.max() + 1], [-0.5, 0.5]])
    return Frame(step, "atoms", box, "pp ff pp", list(ATOM_COLS), data, "synthetic")


def contacts_frame(id1, id2, d, f, step=0):
    data = np.zeros((len(id1), 8))
    data[:, 0], data[:, 1] = id1, id2
    data[:, 2:4], data[:, 5:7] = d, f
    return Frame(step, "local", np.zeros((3, 2)), "pp ff pp", list(CONTACT_COLS), data, "synthetic")


def profile_of(frames, kernel, bins, lo=0.0, hi=20.0):
    acc = ProfileAccumulator(PLANE, kernel, 2, grid_lo=lo, grid_hi=hi)
    for a, c in frames:
        acc.add(a, c)
    return acc.fields(np.asarray(bins))


# ---------------------------------------------------------------------------------- kernels

@pytest.mark.parametrize("name", list(KERNELS))
def test_kernel_normalised_and_consistent(name):
    k = make_kernel(name, 0.8)
    total, _ = quad(k.value, -k.cutoff - 1, k.cutoff + 1, points=[-k.cutoff, k.cutoff, 0],
                    limit=200)
    assert total == pytest.approx(1.0, abs=1e-10)
    u = np.linspace(-k.cutoff + 1e-3, k.cutoff - 1e-3, 41)
    # C' = psi and psi' = derivative (smooth kernels), C from -inf to u equals the quadrature
    e = 1e-6
    assert np.allclose((k.cdf(u + e) - k.cdf(u - e)) / (2 * e), k.value(u), atol=1e-6)
    assert k.cdf(-k.cutoff - 1) == 0 and k.cdf(k.cutoff + 1) == pytest.approx(1.0)
    if name != "heaviside":
        h = 1e-6
        num = (k.value(u + h) - k.value(u - h)) / (2 * h)
        assert np.allclose(k.derivative(u), num, atol=1e-5)
    ya, yb, y = 0.3, 1.1, 0.5
    seg, _ = quad(lambda s: k.value(y - ya - s * (yb - ya)), 0, 1, limit=200, points=[0.25])
    assert k.segment(y, ya, yb) == pytest.approx(seg, rel=1e-8)
    assert k.segment(y, ya, ya) == pytest.approx(float(k.value(y - ya)))


def test_normal_cdf_and_hat_window_mass_equal_scipy():
    """kernels.ndtr (math.erf, no scipy import) equal to scipy.special.ndtr to round-off; the
    Gaussian's hat-window mass (Gauss-Legendre) equal to adaptive quadrature to 1e-15."""
    from scipy.special import ndtr as scipy_ndtr

    from coarsegrain.kernels import _hat_window_mass, ndtr

    x = np.random.default_rng(3).uniform(-8.0, 8.0, 20000)
    ref = scipy_ndtr(x)
    assert np.all(np.abs(ndtr(x) - ref) <= np.minimum(2.3e-16, 1e-14 * ref))
    assert ndtr(0.0) == 0.5 and ndtr(-30.0) == pytest.approx(scipy_ndtr(-30.0), rel=1e-14)
    c = 3.0
    norm = float(scipy_ndtr(c) - scipy_ndtr(-c))
    for r in (1 / 80, 1 / 20, 0.3, 1.0, 2.0):
        val, _ = quad(lambda t, r=r: (1 - abs(t)) * (scipy_ndtr(c - t * r)
                                                     - scipy_ndtr(-c - t * r)),
                      -1.0, 1.0, points=[0.0], epsabs=1e-15, epsrel=1e-13)
        assert _hat_window_mass(c, r) == pytest.approx(val / norm, rel=1e-15, abs=0)


def _binary_run(tmp_path, steps=(100, 200, 300), n=50):
    """:func:`synthetic_run` with the DEM runner's binary frames (atoms.<step>.bin,
    contacts.<step>.bin): the frames a run directory has by default."""
    from dem_inputs.dumps import write_binary_dump

    run = synthetic_run(tmp_path, steps, n, contacts=True)
    for step in steps:
        for kind, cols in (("atoms", ATOM_COLS), ("contacts", CONTACT_COLS)):
            text = run / "dumps" / f"{kind}.{step}.dump.gz"
            fr = next(iter(iter_dump(text)))
            write_binary_dump(run / "dumps" / f"{kind}.{step}.bin", step, list(cols), fr.data,
                              fr.box, "pp ff pp", kind="atoms" if kind == "atoms" else "local")
            text.unlink()
    return run


def test_small_profile_imports_neither_numba_nor_pandas_and_writes_pandas_bytes(tmp_path):
    """Start-up: a small run's profile (binary frames, below profile.COMPILED_FROM
    particle-frames) runs on the numpy deposits and writes its table without pandas; the
    table is byte for byte what pandas writes for the same fields (DataFrame.to_csv)."""
    run = _binary_run(tmp_path)
    out = tmp_path / "f.csv"
    argv = ["coarsegrain", "profile", str(run), "--out", str(out), "--quiet"]
    code = ("import runpy, sys\n"
            f"sys.argv = {argv!r}\n"
            "try:\n"
            "    runpy.run_module('coarsegrain', run_name='__main__', alter_sys=True)\n"
            "except SystemExit as e:\n"
            "    assert not e.code, e.code\n"
            "print('heavy:', *(m for m in ('numba', 'scipy', 'pandas') if m in sys.modules))\n")
    got = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True)
    assert got.stdout.splitlines()[-1] == "heavy:", got.stdout[-300:] + got.stderr[-300:]
    from coarsegrain.pipeline import coarse_grain
    from granular_case.case import load_case

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        table, _ = coarse_grain([run], load_case(run / "case.yaml"))
    assert len(table) == 40 and table["rho"].notna().all()
    assert out.read_text() == table.to_csv(index=False, float_format="%.10g")


def test_field_table_csv_equals_pandas_to_csv_byte_for_byte(tmp_path):
    """write_table_csv: the header, %.10g floats, NaN as an empty field, inf, -0, tiny and
    huge exponents, integers, exactly as DataFrame.to_csv(index=False, float_format="%.10g")."""
    import io

    import pandas as pd

    from coarsegrain.pipeline import FLOAT_FORMAT
    from granular_case.io import write_table_csv

    rng = np.random.default_rng(2)
    cols = {"y": np.linspace(0.125, 11.875, 48),
            "phi": rng.uniform(0.7, 0.8, 48),
            "v_err": np.where(rng.uniform(size=48) < 0.3, np.nan, rng.normal(size=48) * 1e-7),
            "odd": np.array([np.inf, -np.inf, -0.0, 0.0, 1e-300, 1.23456789012345e17, 1 / 3,
                             -2.5e-5] * 6),
            "count": np.arange(48)}
    buf = io.StringIO()
    write_table_csv(buf, cols, FLOAT_FORMAT)
    assert buf.getvalue() == pd.DataFrame(cols).to_csv(index=False, float_format="%.10g")
    rows = [line.split(",") for line in buf.getvalue().splitlines()[1:]]
    assert sum(r[2] == "" for r in rows) == np.isnan(cols["v_err"]).sum() > 5  # NaN: empty
    assert [r[3] for r in rows[:8]] == ["inf", "-inf", "-0", "0", "1e-300", "1.23456789e+17",
                                        "0.3333333333", "-2.5e-05"]


def test_gaussian_is_cut_at_three_sigma_and_renormalised():
    k = make_kernel("gaussian", 1.0)
    assert k.value(3.01) == 0.0
    full = np.exp(-0.5) / np.sqrt(2 * np.pi)
    assert k.value(1.0) == pytest.approx(full / 0.9973002039367398, rel=1e-12)


# ---------------------------------------------------------------------------------- point fields

@pytest.mark.parametrize("name,width", [("gaussian", 1.0), ("lucy", 1.5), ("gaussian", 0.5)])
def test_density_velocity_shear_rate_equal_exact_kernel_sums(name, width):
    rng = np.random.default_rng(7)
    n = 3000
    y = rng.uniform(0, 20, n)
    m = rng.uniform(0.5, 1.5, n)
    vx = 0.1 * y**1.5 + rng.normal(0, 0.05, n)
    vy = rng.normal(0, 0.05, n)
    k = make_kernel(name, width)
    bins = np.linspace(3, 17, 57)
    mean, _, _ = profile_of([(atoms_frame(y, vx, vy, mass=m), None)], k, bins)
    lx = 10.0
    rho = exact_point_sum(k, bins, y, m) / lx
    jx = exact_point_sum(k, bins, y, m * vx) / lx
    drho = exact_point_sum(k, bins, y, m, derivative=True) / lx
    djx = exact_point_sum(k, bins, y, m * vx, derivative=True) / lx
    v = jx / rho
    gd = np.abs((djx - v * drho) / rho)
    # sub-grid interpolation error: O((h/w)^2), 3.4e-4 for Lucy at h = w/20; the Gaussian's cut
    # at 3w (1.1 % of the peak) is read through the node hats, not point-sampled as in the
    # exact sum here: 1.3e-4
    tol = 5e-4
    assert np.allclose(mean["rho"], rho, rtol=tol)
    assert np.allclose(mean["v"], v, rtol=tol)
    if name != "gaussian":
        # (the cut Gaussian's gradient adds the delta functions of its steps at 3w, which a sum
        # of smooth psi' over point particles misses: see test_linear_shear_gives_exact_rate)
        assert np.allclose(mean["gamma_dot"], gd, rtol=5e-3, atol=5e-4 * gd.max())
    assert np.allclose(mean["n"], exact_point_sum(k, bins, y, np.ones(n)) / lx, rtol=tol)
    # the smooth test function: shear rate near d(0.1 y^1.5)/dy where grains are dense
    assert mean["gamma_dot"][20] == pytest.approx(0.15 * np.sqrt(bins[20]), rel=0.1)


@pytest.mark.parametrize("name,width", [("gaussian", 1.0), ("gaussian", 2.5), ("lucy", 1.5),
                                        ("heaviside", 1.0)])
def test_linear_shear_gives_exact_rate(name, width):
    """Grains on a fine regular lattice (uniform density) moving with v = a y: every kernel must
    give gamma_dot = a and v = a y exactly (up to the lattice). The cut Gaussian gets this only
    with the delta terms of its steps at 3w in its gradient (without them: 2.7 % low)."""
    a = 0.37
    # lattice spacing a divisor of every sub-grid spacing w/20 used here: uniform node deposits
    # (the Heaviside gradient reads single nodes, so an aliased lattice would bias it)
    y = np.arange(0.0, 30.0, 0.0025) + 0.00125
    k = make_kernel(name, width)
    bins = np.linspace(10, 20, 21)
    mean, _, _ = profile_of([(atoms_frame(y, a * y, np.zeros_like(y)), None)], k, bins)
    assert np.allclose(mean["v"], a * bins, rtol=1e-6)
    assert np.allclose(mean["gamma_dot"], a, rtol=2e-3), (name, mean["gamma_dot"] / a - 1)


@pytest.mark.parametrize("name,width", [("gaussian", 1.0), ("lucy", 1.5), ("heaviside", 1.0)])
def test_vorticity_of_linear_shear_and_spin_equal_exact_kernel_sums(name, width):
    """v_x = a y on a fine lattice: omega_z = 1/2 (dv_y/dx - dv_x/dy) = -a/2 exactly. Spin: the
    inertia-weighted mean grain angular velocity sum m r^2 omega psi / sum m r^2 psi, equal to
    the exact kernel sums for random grains, radii and spins."""
    a = 0.37
    y = np.arange(0.0, 30.0, 0.0025) + 0.00125
    k = make_kernel(name, width)
    bins = np.linspace(10, 20, 21)
    mean, _, _ = profile_of([(atoms_frame(y, a * y, np.zeros_like(y)), None)], k, bins)
    assert np.allclose(mean["vorticity"], -a / 2, rtol=2e-3)
    assert np.allclose(mean["spin"], 0.0, atol=1e-15)  # omegaz = 0 in the frame
    rng = np.random.default_rng(11)
    n = 3000
    yr = rng.uniform(0, 20, n)
    r = rng.uniform(0.4, 0.6, n)
    m = np.pi * r**2
    frame = atoms_frame(yr, rng.normal(0, 0.1, n), mass=m, radius=r)
    omega = 0.2 - 0.03 * yr + rng.normal(0, 0.05, n)
    frame.data[:, ATOM_COLS.index("omegaz")] = omega
    bins = np.linspace(3, 17, 57)
    mean, _, _ = profile_of([(frame, None)], k, bins)
    exact = (exact_point_sum(k, bins, yr, m * r**2 * omega)
             / exact_point_sum(k, bins, yr, m * r**2))
    # (Heaviside: a grain within h = w/20 of a box edge counts in part, by design: 1e-2)
    tol = 1e-2 if name == "heaviside" else 5e-4
    assert np.allclose(mean["spin"], exact, rtol=tol, atol=tol * np.abs(exact).max())


@pytest.mark.parametrize("name", ["gaussian", "lucy"])
def test_subgrid_error_is_small_against_standard_errors(monkeypatch, name):
    """The default sub-grid (h = w/SUBGRID_PER_WIDTH) against a 4x finer one, on 30 frames of a
    linear shear of 2000 random grains with random contacts: every field within 0.05 standard
    errors, except the cut Gaussian's gamma_dot (its steps at 3w are read through hats of width
    h: an h-dependent noise), whose rms z-score against the exact rate must match the finer
    grid's to 5 % (benchmarks/subgrid_error.py has the full-size numbers)."""
    import coarsegrain.profile as prof

    rng = np.random.default_rng(21)
    n, lx, h = 2000, 25.0, 40.0
    frames = []
    for s in range(30):
        y = rng.uniform(0.5, h - 0.5, n)
        frame = atoms_frame(y, y / h + rng.normal(0, 0.05, n), rng.normal(0, 0.05, n),
                            radius=rng.uniform(0.4, 0.6, n), lx=lx, step=s)
        i1 = np.tile(np.arange(1, n + 1), 2)
        i2 = (i1 - 1 + np.repeat([1, 2], n)) % n + 1
        frames.append((frame, contacts_frame(i1, i2, rng.normal(0, 0.7, (2 * n, 2)),
                                             rng.normal(0, 1.0, (2 * n, 2)), s)))
    bins = np.linspace(4.0, h - 4.0, 65)
    k = make_kernel(name, 1.0)
    res = {}
    for per in (prof.SUBGRID_PER_WIDTH, 4 * prof.SUBGRID_PER_WIDTH):
        monkeypatch.setattr(prof, "SUBGRID_PER_WIDTH", per)
        res[per] = profile_of(frames, k, bins, lo=0.0, hi=h)
    (m, e, _), (ref, ref_e, _) = res.values()
    for key in ("rho", "phi", "v", "dv", "sxx", "syy", "sxy", "syx", "p", "tau"):
        assert np.max(np.abs(m[key] - ref[key]) / e[key]) < 0.05, key
    if name == "lucy":
        assert np.max(np.abs(m["gamma_dot"] - ref["gamma_dot"]) / e["gamma_dot"]) < 0.05
    z = np.sqrt(np.mean(((m["gamma_dot"] - 1 / h) / e["gamma_dot"]) ** 2))
    z_ref = np.sqrt(np.mean(((ref["gamma_dot"] - 1 / h) / ref_e["gamma_dot"]) ** 2))
    assert z == pytest.approx(z_ref, rel=0.05)


@pytest.mark.parametrize("name", list(KERNELS))
def test_mass_integrates_to_total_mass(name):
    rng = np.random.default_rng(3)
    y = rng.uniform(5, 15, 500)
    m = rng.uniform(0.5, 1.0, 500)
    k = make_kernel(name, 0.7)
    bins = np.arange(0.0, 20.0, 0.01) + 0.005
    mean, _, _ = profile_of([(atoms_frame(y, mass=m), None)], k, bins)
    # rectangle rule with bins 0.01 apart: exact to ~1e-8 for smooth kernels; a top-hat's edges
    # add up to 0.01/(2*0.7) per grain, of random sign (~3e-4 / sqrt(500))
    rel = 1e-4 if name == "heaviside" else 1e-6
    assert mean["rho"].sum() * 0.01 * 10.0 == pytest.approx(m.sum(), rel=rel)
    phi_total = mean["phi"].sum() * 0.01 * 10.0
    assert phi_total == pytest.approx(500 * np.pi * 0.25, rel=rel)


def test_kinetic_stress_of_known_fluctuations():
    # pairs of grains at the same height with v = (U + a, b) and (U - a, -b): the coarse-grained
    # velocity is U and the kinetic stress is rho (a^2, a b; a b, b^2) exactly
    rng = np.random.default_rng(5)
    y0 = rng.uniform(0, 20, 800)
    y = np.concatenate([y0, y0])
    a, b, U = 0.3, -0.2, 1.7
    vx = np.concatenate([np.full(800, U + a), np.full(800, U - a)])
    vy = np.concatenate([np.full(800, b), np.full(800, -b)])
    mean, _, _ = profile_of([(atoms_frame(y, vx, vy), None)], make_kernel("gaussian", 1.0),
                            np.linspace(4, 16, 13))
    assert np.allclose(mean["v"], U, rtol=1e-12)
    assert np.allclose(mean["sxx_kinetic"], mean["rho"] * a * a, rtol=1e-9)
    assert np.allclose(mean["syy_kinetic"], mean["rho"] * b * b, rtol=1e-9)
    assert np.allclose(mean["sxy_kinetic"], mean["rho"] * a * b, rtol=1e-9)
    assert np.allclose(mean["dv"], np.hypot(a, b), rtol=1e-9)


# ---------------------------------------------------------------------------------- contact stress

def staggered_network(sigma, rows=40, cols=10, h=0.866):
    """Staggered lattice (rows h apart, periodic in x, spacing 1); each grain touches its two upper
    neighbours, d = (+-1/2, h). Forces chosen so that sum f (x) d / (1 h) = sigma per grain: the
    branch segments tile every height, so the line-integral stress is uniform for any kernel."""
    j, i = np.divmod(np.arange(rows * cols), cols)
    x = i + 0.5 * (j % 2)
    y = 0.2 + h * j
    up = j < rows - 1
    right = (j + 1) * cols + (i + (j % 2)) % cols
    left = (j + 1) * cols + (i + (j % 2) - 1) % cols
    ids = np.arange(rows * cols) + 1
    id1 = np.concatenate([right[up], left[up]]) + 1
    id2 = np.concatenate([ids[up], ids[up]])
    nu = int(up.sum())
    d = np.concatenate([np.tile([0.5, h], (nu, 1)), np.tile([-0.5, h], (nu, 1))])
    s_ax = np.array([sigma["xx"], sigma["yx"]])  # sigma_a x, a = x, y
    s_ay = np.array([sigma["xy"], sigma["yy"]])
    f = np.concatenate([np.tile((s_ay + 2 * h * s_ax) / 2, (nu, 1)),
                        np.tile((s_ay - 2 * h * s_ax) / 2, (nu, 1))])
    return atoms_frame(y, x=x, lx=float(cols)), contacts_frame(id1, id2, d, f), y.max()


@pytest.mark.parametrize("name,width", [("gaussian", 1.0), ("lucy", 1.7), ("heaviside", 1.5),
                                        ("gaussian", 0.6)])
def test_uniform_contact_network_gives_exact_uniform_stress(name, width):
    s = {"xx": 1.3, "yy": 2.1, "xy": 0.4, "yx": 0.35}
    atoms, contacts, top = staggered_network(s)
    bins = np.linspace(8, top - 8, 61)
    mean, _, _ = profile_of([(atoms, contacts)], make_kernel(name, width), bins, hi=top)
    for p, val in s.items():
        assert np.allclose(mean[f"s{p}_contact"], val, rtol=2e-4), p
    assert np.allclose(mean["p"], (1.3 + 2.1) / 2, rtol=2e-4)
    tau = np.hypot((1.3 - 2.1) / 2, (0.4 + 0.35) / 2)
    assert np.allclose(mean["tau"], tau, rtol=2e-4)
    assert np.allclose(mean["mu"], tau / 1.7, rtol=2e-4)


def test_contact_stress_equals_exact_line_integrals_of_random_contacts():
    rng = np.random.default_rng(11)
    n = 400
    y = rng.uniform(2, 18, n)
    atoms = atoms_frame(y)
    id1 = np.arange(1, n + 1)
    id2 = rng.permutation(id1)
    keep = id1 != id2
    pairs = np.unique(np.sort(np.stack([id1[keep], id2[keep]], 1), axis=1), axis=0)
    id1, id2 = pairs[:, 0], pairs[:, 1]
    d = rng.normal(0, 0.6, (len(id1), 2))
    f = rng.normal(0, 1.0, (len(id1), 2))
    k = make_kernel("gaussian", 1.0)
    bins = np.linspace(1, 19, 73)
    mean, _, _ = profile_of([(atoms, contacts_frame(id1, id2, d, f))], k, bins)
    y1 = y[id1 - 1]
    seg = k.segment(bins[:, None], (y1 - d[:, 1])[None, :], y1[None, :])
    exact_xy = seg @ (f[:, 0] * d[:, 1]) / 10.0
    exact_yy = seg @ (f[:, 1] * d[:, 1]) / 10.0
    scale = np.abs(exact_yy).max()
    assert np.abs(mean["sxy_contact"] - exact_xy).max() < 1e-3 * scale
    assert np.abs(mean["syy_contact"] - exact_yy).max() < 1e-3 * scale
    # the integral of the stress over y is the total sum of f d over the slab (momentum flux)
    fine = np.arange(-3.5, 23.5, 0.01) + 0.005
    mean, _, _ = profile_of([(atoms, contacts_frame(id1, id2, d, f))], k, fine, lo=-4, hi=24)
    assert mean["syy_contact"].sum() * 0.01 * 10 == pytest.approx((f[:, 1] * d[:, 1]).sum(),
                                                                  rel=1e-6)


# ---------------------------------------------------------------------------------- averaging

def test_block_sums_bounded_and_exact():
    bs = BlockSums(max_blocks=4)
    rng = np.random.default_rng(0)
    xs = rng.normal(size=(101, 3))
    for x in xs:
        bs.add(x)
    assert len(bs.blocks) < 8 and bs.block_len == 16
    assert np.allclose(bs.mean(), xs.mean(axis=0))
    means = bs.block_means(32)
    assert np.allclose(means[0], xs[:32].mean(axis=0))


def test_autocorrelation_time_of_ar1():
    rng = np.random.default_rng(2)
    phi = 0.8
    x = np.zeros(200_000)
    noise = rng.normal(size=x.size)
    for i in range(1, x.size):
        x[i] = phi * x[i - 1] + noise[i]
    expected = (1 + phi) / (2 * (1 - phi))  # 4.5 frames
    assert integrated_autocorrelation_time(x) == pytest.approx(expected, rel=0.1)
    assert integrated_autocorrelation_time(noise) == pytest.approx(0.5, abs=0.05)


def test_time_average_and_block_errors_of_independent_frames():
    rng = np.random.default_rng(9)
    frames, vals = [], []
    y = rng.uniform(0, 20, 2000)
    for step in range(200):
        u = rng.normal(1.0, 0.2)
        vals.append(u)
        frames.append((atoms_frame(y, vx=np.full(2000, u), step=step), None))
    mean, err, info = profile_of(frames, make_kernel("gaussian", 1.0), np.linspace(5, 15, 5))
    assert np.allclose(mean["v"], np.mean(vals), rtol=1e-12)
    # independent frames: error = std / sqrt(N) up to the scatter of a ~40-block estimate
    assert np.allclose(err["v"], np.std(vals, ddof=1) / np.sqrt(200), rtol=0.35)
    assert info["tau_int_frames"] < 1.5


# ---------------------------------------------------------------------------------- readers

def write_text_dump(path, frames, kind="atoms", gz=True):
    opener = gzip.open if gz else open
    with opener(path, "wt") as f:
        for step, columns, data, box in frames:
            item = "ATOMS" if kind == "atoms" else "ENTRIES"
            f.write(f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF {item}\n{len(data)}\n")
            f.write("ITEM: BOX BOUNDS pp ff pp\n")
            for lo, hi in box:
                f.write(f"{lo:.16e} {hi:.16e}\n")
            f.write(f"ITEM: {item} {' '.join(columns)}\n")
            np.savetxt(f, data, fmt="%.10g")


def synthetic_run(tmp_path, steps=(100, 200, 300), n=50, contacts=True, jitter=0.0):
    """A tiny plane-shear run directory; ``jitter``: the flowing grains' vx get that much white
    noise per frame (else every frame is the same)."""
    run = tmp_path / "run"
    (run / "dumps").mkdir(parents=True)
    rng = np.random.default_rng(4)
    y = rng.uniform(1, 9, n)
    types = np.ones(n)
    types[:5], types[5:10] = 2, 3
    y[:5], y[5:10] = 0.0, 10.0
    noise = np.random.default_rng(5)
    for step in steps:
        vx = y / 10 + (jitter * noise.normal(size=n) if jitter else 0.0)
        fr = atoms_frame(y, vx=vx, types=types, step=step)
        fr.data[5:10, 7] = 1.0
        write_text_dump(run / "dumps" / f"atoms.{step}.dump.gz",
                        [(step, fr.columns, fr.data, fr.box)])
        if contacts:
            c = np.array([[11, 12, 0.5, 0.8, 0, 0.1, 0.2, 0], [12, 13, -0.7, 0.6, 0, 0, 0.3, 0]])
            write_text_dump(run / "dumps" / f"contacts.{step}.dump.gz",
                            [(step, CONTACT_COLS, c, fr.box)], kind="local")
    (run / "case.yaml").write_text(
        "name: synth\ngeometry: plane_shear\ndimension: 2\ndomain: {H: 10}\n"
        "loading: {pressure: 1.0, wall_velocity: 1.0}\n")
    (run / "manifest.json").write_text(json.dumps({
        "status": "complete", "dt": 0.01, "wall_velocity": 1.0, "H_nominal": 10.0,
        "measured_phase": {"start_step": 100, "end_step": 300}}))
    return run


def test_text_reader_plain_and_gzip_agree(tmp_path):
    fr = atoms_frame(np.linspace(0, 5, 20))
    frames = [(s, fr.columns, fr.data, fr.box) for s in (0, 10)]
    write_text_dump(tmp_path / "a.dump", frames, gz=False)
    write_text_dump(tmp_path / "a.dump.gz", frames, gz=True)
    plain = list(iter_dump(tmp_path / "a.dump"))
    gzed = list(iter_dump(tmp_path / "a.dump.gz"))
    assert [f.step for f in plain] == [0, 10] == [f.step for f in gzed]
    assert np.array_equal(plain[1].data, gzed[1].data)
    assert np.allclose(plain[0].data, fr.data, rtol=1e-9)


@pytest.mark.parametrize("gz", [False, True])
def test_large_text_dumps_are_streamed_to_the_same_frames(tmp_path, monkeypatch, gz):
    """Files above WHOLE_FILE_BYTES are read line by line: the same frames as in one go, the
    fraction read rising to 1, and the same errors for a frame cut short."""
    from coarsegrain import readers
    fr = atoms_frame(np.linspace(0, 5, 200))
    path = tmp_path / ("a.dump.gz" if gz else "a.dump")
    write_text_dump(path, [(s, fr.columns, fr.data, fr.box) for s in range(0, 100, 10)], gz=gz)
    whole = list(iter_dump(path))
    monkeypatch.setattr(readers, "WHOLE_FILE_BYTES", 0)
    streamed = list(iter_dump(path))
    assert [f.step for f in streamed] == [f.step for f in whole] == list(range(0, 100, 10))
    for a, b in zip(whole, streamed, strict=True):
        assert a.columns == b.columns and np.array_equal(a.data, b.data)
    fractions = [f.read_fraction for f in streamed]
    assert fractions[-1] == 1.0 and np.all(np.diff(fractions) >= 0)
    if not gz:  # plain: byte positions, frames of one size (gzip: by its read chunks)
        assert fractions == pytest.approx(np.arange(1, 11) / 10, abs=0.01)
    raw = gzip.decompress(path.read_bytes()) if gz else path.read_bytes()
    cut = tmp_path / ("cut.dump.gz" if gz else "cut.dump")
    lines = raw.decode().splitlines(keepends=True)[:-5]
    write = gzip.open if gz else open
    with write(cut, "wt") as f:
        f.write("".join(lines))
    with pytest.raises(DumpError, match=rf"{cut.name}: frame step 90: truncated: 195 of 200 rows"):
        list(iter_dump(cut))


def _corrupt_cases(tmp_path):
    fr = atoms_frame(np.linspace(0, 5, 20))
    good = [(0, fr.columns, fr.data, fr.box), (10, fr.columns, fr.data, fr.box)]
    write_text_dump(tmp_path / "good.dump", good, gz=False)
    text = (tmp_path / "good.dump").read_text().splitlines(keepends=True)
    cases = {}
    cases["truncated"] = ("".join(text[:-3]), r"frame step 10: truncated: 17 of 20 rows")
    bad = list(text)
    bad[12] = bad[12].replace(bad[12].split()[3], "1.0.3", 1)
    cases["unparsable"] = ("".join(bad), r"frame step 0: (unparsable numbers|row)")
    cases["header"] = ("".join(text[:3]), r"frame step 0: truncated")
    return cases


@pytest.mark.parametrize("case", ["truncated", "unparsable", "header"])
def test_corrupt_text_dumps_name_file_and_frame(tmp_path, case):
    content, pattern = _corrupt_cases(tmp_path)[case]
    path = tmp_path / f"{case}.dump"
    path.write_text(content)
    with pytest.raises(DumpError, match=pattern) as e:
        list(iter_dump(path))
    assert str(path) in str(e.value)


def test_corrupt_gzip_and_missing_column_and_count_change(tmp_path):
    run = synthetic_run(tmp_path)
    gz = run / "dumps" / "atoms.200.dump.gz"
    raw = gz.read_bytes()
    gz.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(DumpError, match="atoms.200.dump.gz"):
        list(iter_dump(gz))
    fr = atoms_frame(np.linspace(0, 5, 20))
    cols = [c for c in fr.columns if c != "mass"]
    data = np.delete(fr.data, fr.columns.index("mass"), axis=1)
    write_text_dump(tmp_path / "nomass.dump.gz", [(5, cols, data, fr.box)])
    with pytest.raises(DumpError, match=r"nomass.dump.gz: frame step 5: missing required.*mass"):
        profile_of([(next(iter_dump(tmp_path / "nomass.dump.gz")), None)],
                   make_kernel("gaussian", 1.0), np.linspace(1, 4, 4))
    small = atoms_frame(np.linspace(0, 5, 19))
    write_text_dump(tmp_path / "a.1.dump", [(1, fr.columns, fr.data, fr.box)], gz=False)
    write_text_dump(tmp_path / "a.2.dump", [(2, small.columns, small.data, small.box)], gz=False)
    with pytest.raises(DumpError, match=r"a.2.dump: frame step 2: atom count changed from 20 "):
        list(iter_run_frames([tmp_path / "a.1.dump", tmp_path / "a.2.dump"], []))


def test_contact_frames_paired_by_step(tmp_path):
    run = synthetic_run(tmp_path)
    atoms = sorted((run / "dumps").glob("atoms.*"), key=lambda p: int(p.name.split(".")[1]))
    contacts = sorted((run / "dumps").glob("contacts.*"), key=lambda p: int(p.name.split(".")[1]))
    pairs = list(iter_run_frames(atoms, contacts))
    assert [(a.step, c.step) for a, c in pairs] == [(100, 100), (200, 200), (300, 300)]
    with pytest.raises(DumpError, match="atom frame step 200 has no contact frame"):
        list(iter_run_frames(atoms, [contacts[0], contacts[2]]))


def _run_files(run):
    def files(prefix):
        return sorted((run / "dumps").glob(prefix + ".*"), key=lambda p: int(p.name.split(".")[1]))
    return files("atoms"), files("contacts")


def _read_until_error(frames):
    """(steps read, the error's message or None)."""
    steps = []
    try:
        for a, _ in frames:
            steps.append(a.step)
    except DumpError as e:
        return steps, str(e)
    return steps, None


def _reading_threads():
    return [t for t in threading.enumerate() if t.name == "coarsegrain-read-ahead"]


def test_read_ahead_gives_the_same_frames_and_the_same_errors_in_place(tmp_path):
    run = synthetic_run(tmp_path, steps=(100, 200, 300, 400, 500))
    atoms, contacts = _run_files(run)
    plain = list(iter_run_frames(atoms, contacts))
    ahead = list(run_frames(atoms, contacts, ahead=2))
    assert [a.step for a, _ in ahead] == [a.step for a, _ in plain] == [100, 200, 300, 400, 500]
    for (a, c), (a2, c2) in zip(plain, ahead, strict=True):
        assert np.array_equal(a.data, a2.data) and np.array_equal(c.data, c2.data)
    # a frame cut short: the frames before it arrive, then the error the plain reader raises
    raw = atoms[3].read_bytes()
    atoms[3].write_bytes(raw[: len(raw) // 2])
    want = _read_until_error(iter_run_frames(atoms, contacts))
    assert want[0] == [100, 200, 300] and "atoms.400.dump.gz" in want[1]
    for depth in (1, 2, 8):
        assert _read_until_error(run_frames(atoms, contacts, ahead=depth)) == want
    assert not _reading_threads()
    # stopping early stops the reading thread and closes the files' generators
    frames = run_frames(atoms[:3], contacts[:3], ahead=1)
    assert next(frames)[0].step == 100 and len(_reading_threads()) == 1
    frames.close()
    assert not _reading_threads()
    with pytest.raises(DumpError, match="read-ahead -1: must be >= 0"):
        run_frames(atoms, contacts, ahead=-1)


def test_fields_are_the_same_with_and_without_the_reading_thread(tmp_path, capsys):
    from coarsegrain.pipeline import coarse_grain
    run = synthetic_run(tmp_path, steps=(100, 150, 200, 250, 300))
    case = {"name": "synth", "geometry": "plane_shear", "dimension": 2,
            "loading": {"wall_velocity": 1.0}}
    t0, m0 = coarse_grain([run], case, bins=20, read_ahead=0)
    t2, m2 = coarse_grain([run], case, bins=20)
    assert m0["window"]["frames"] == m2["window"]["frames"] == 5
    assert t0.columns.equals(t2.columns)
    assert np.array_equal(t0.to_numpy(), t2.to_numpy(), equal_nan=True)
    assert main(["profile", str(run), "--out", str(tmp_path / "f.csv"), "--read-ahead",
                 "-2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["coarsegrain: error: --read-ahead -2: must be >= 0 frames"]


def _progress_lines(err):
    """(frames, percent) of each progress line written to stderr."""
    import re
    assert err.endswith("\n")  # the last progress line is ended
    return [(int(m[1]), int(m[2])) for m in re.finditer(r"\r?coarsegrain: (\d+) frames?, "
                                                          r"(\d+)% read", err)]


def test_progress_counts_the_files_and_the_bytes_read(tmp_path, capsys):
    from coarsegrain.pipeline import coarse_grain
    steps = tuple(range(100, 2100, 100))
    run = synthetic_run(tmp_path, steps=steps)
    manifest = json.loads((run / "manifest.json").read_text())
    manifest["measured_phase"]["end_step"] = steps[-1]
    (run / "manifest.json").write_text(json.dumps(manifest))
    case = {"name": "synth", "geometry": "plane_shear", "dimension": 2,
            "loading": {"wall_velocity": 1.0}}
    # one file per frame (the DEM runner's): every 5 % of the 20 files, the last at 100 %
    coarse_grain([run], case, bins=10, show_progress=True)
    lines = _progress_lines(capsys.readouterr().err)
    assert lines == [(k, 5 * k) for k in range(1, 21)]
    # one file of all 20 frames: by its bytes, rising in steps of >= 5 %, ending at 100 %
    frames = [next(iter_dump(p)) for p in _run_files(run)[0]]
    one = tmp_path / "all.dump.gz"
    write_text_dump(one, [(f.step, f.columns, f.data, f.box) for f in frames])
    fractions = [f.read_fraction for f in iter_dump(one)]
    assert fractions[-1] == 1.0 and np.all(np.diff(fractions) > 0)
    assert fractions == pytest.approx(np.arange(1, 21) / 20, abs=0.01)  # frames of one size
    with pytest.warns(UserWarning, match="no contact dumps"):
        coarse_grain([one], case, bins=10, show_progress=True, dt=0.01)
    lines = _progress_lines(capsys.readouterr().err)
    assert lines[-1] == (20, 100) and [n for n, _ in lines] == sorted(n for n, _ in lines)
    assert all(b - a >= 5 for (_, a), (_, b) in zip(lines, lines[1:], strict=False))
    assert len(lines) == 20  # frames of 5 % each
    coarse_grain([run], case, bins=10, show_progress=False)
    assert capsys.readouterr().err == ""


def test_progress_overwrites_on_a_terminal_and_writes_lines_to_a_log():
    import io

    from coarsegrain.progress import ReadProgress

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    files = [Path(f"atoms.{k}.bin") for k in range(20)]
    frames = [Frame(k, "atoms", np.zeros((3, 2)), "pp pp pp", [], np.empty((0, 0)), str(p), 1.0)
              for k, p in enumerate(files)]
    outputs = {}
    for name, stream in (("log", io.StringIO()), ("terminal", Terminal())):
        for _ in ReadProgress(files, stream=stream).track((f, None) for f in frames):
            pass
        outputs[name] = stream.getvalue()
    log = outputs["log"].splitlines()
    assert "\r" not in outputs["log"] and len(log) == 20
    assert log[0] == "coarsegrain: 1 frame, 5% read"
    assert log[-1] == "coarsegrain: 20 frames, 100% read"
    term = outputs["terminal"]
    assert term.count("\r") == 20 and term.count("\n") == 1 and term.endswith("100% read\n")
    assert _progress_lines(term) == _progress_lines(outputs["log"])


def test_cli_writes_contract_table_and_json(tmp_path, capsys):
    run = synthetic_run(tmp_path)
    out = tmp_path / "out" / "fields.csv"
    assert main(["profile", str(run), "--out", str(out), "--bins", "20", "--quiet"]) == 0
    import pandas as pd
    table = pd.read_csv(out)
    for col in ("y", "phi", "v", "p", "tau", "mu", "gamma_dot", "I", "g", "rho", "sxx", "syy",
                "sxy", "dv", "vy", "v_err", "syy_err"):
        assert col in table.columns, col
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["case"]["name"] == "synth"
    assert meta["coarse_graining"]["kernel"] == "gaussian" and meta["coarse_graining"]["bins"] == 20
    assert meta["window"]["frames"] == 3 and meta["window"]["start_step"] == 100
    measured = meta["geometry_measured"]
    assert measured["H"] == 10.0 and measured["wall_velocity"] == 1.0
    assert measured["slip_fraction"] == pytest.approx(
        (abs(measured["v_near_low"]) + abs(measured["v_near_high"] - 1.0)), rel=1e-12)
    assert table["y"].iloc[-1] == pytest.approx(10 - 0.25)
    assert sorted(p.name for p in out.parent.iterdir()) == ["fields.csv", "fields.json",
                                                            "fields_blocks.csv.gz"]
    # skip a strain of 0.15 (= 0.15 H / V = 1.5 time units = 150 steps): only step 300 remains
    assert main(["profile", str(run), "--out", str(out), "--skip-strain", "0.15", "--quiet"]) == 0
    assert json.loads(out.with_suffix(".json").read_text())["window"]["frames"] == 1


def test_block_values_round_trip_and_leave_the_table_unchanged(tmp_path):
    """The CLI writes each time block's fields beside the table (fields_blocks.csv.gz, declared
    in coarse_graining.block_values); the field table is byte for byte the one written without
    them, and the blocks read back give the table's errors: std over blocks (ddof 1) /
    sqrt(blocks) = <field>_err to the 10 digits of the files."""
    import pandas as pd

    from coarsegrain.pipeline import BLOCK_FIELDS, block_file, coarse_grain_widths, write_fields

    run = synthetic_run(tmp_path, steps=tuple(range(100, 4100, 100)), jitter=0.3)
    manifest = json.loads((run / "manifest.json").read_text())
    manifest["measured_phase"]["end_step"] = 4000
    (run / "manifest.json").write_text(json.dumps(manifest))
    out = tmp_path / "out" / "fields.csv"
    assert main(["profile", str(run), "--out", str(out), "--bins", "20", "--quiet"]) == 0
    meta = json.loads(out.with_suffix(".json").read_text())
    declared = meta["coarse_graining"]["block_values"]
    nb = meta["coarse_graining"]["blocks"]
    assert declared["file"] == "fields_blocks.csv.gz" and declared["n_blocks"] == nb >= 5
    assert declared["block_frames"] == meta["coarse_graining"]["block_frames"]
    case = {"name": "synth", "geometry": "plane_shear", "dimension": 2,
            "domain": {"H": 10}, "loading": {"pressure": 1.0, "wall_velocity": 1.0}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        [(table, plain_meta, blocks)] = coarse_grain_widths([run], case, widths=[1.0], bins=20,
                                                            as_dataframe=False, blocks=True)
    plain = tmp_path / "plain" / "fields.csv"
    write_fields(table, plain_meta, plain)  # no blocks
    assert out.read_bytes() == plain.read_bytes()
    assert not block_file(plain).exists()
    assert "block_values" not in json.loads(plain.with_suffix(".json").read_text())[
        "coarse_graining"]
    # the same bytes again (gzip header without a time stamp)
    again = tmp_path / "again" / "fields.csv"
    write_fields(table, plain_meta, again, blocks)
    assert block_file(again).read_bytes() == block_file(out).read_bytes()
    back = pd.read_csv(block_file(out))
    fields = pd.read_csv(out)
    assert list(back.columns) == ["block", "y", *declared["fields"]]
    assert declared["fields"] == [c for c in BLOCK_FIELDS if c in fields.columns]
    assert {"v", "gamma_dot", "p", "mu", "g", "phi", "dv"} <= set(declared["fields"])
    assert len(back) == nb * 20
    assert np.array_equal(back["y"].to_numpy().reshape(nb, 20)[3], fields["y"].to_numpy())
    for name in declared["fields"]:
        per_block = back[name].to_numpy().reshape(nb, 20)
        err = fields[f"{name}_err"].to_numpy()
        # (the grains do not move: phi's and the contacts' block values differ by round-off)
        ok = np.isfinite(err) & (err > 1e-9 * np.nanmax(np.abs(fields[name])))
        if name in ("v", "gamma_dot", "g", "dv", "I"):
            assert ok.sum() >= 10, name
        se = np.std(per_block[:, ok], axis=0, ddof=1) / np.sqrt(nb)
        np.testing.assert_allclose(se, err[ok], rtol=1e-7, err_msg=name)
    # v's noise is real (jitter 0.3 over 40 frames): errors well above zero
    assert np.nanmedian(fields["v_err"]) > 1e-3


def test_cli_bad_input_one_line_error(tmp_path, capsys):
    run = synthetic_run(tmp_path)
    (run / "manifest.json").write_text(json.dumps({"status": "running", "dt": 0.01,
                                                    "measured_phase": {}}))
    assert main(["profile", str(run), "--out", str(tmp_path / "f.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "manifest.json" in err[0] and "not 'complete'" in err[0]
    assert not (tmp_path / "f.csv").exists()


# ---------------------------------------------------------------------------------- binary

def _current_lammps() -> str:
    """The project's LAMMPS (dem_inputs' discovery: $DEM_INPUTS_LMP, the wheel's lmp beside this
    Python, then PATH), or a skip: the deck below needs a current LAMMPS (``create_atoms ...
    overlap``), which a legacy one (e.g. Debian's 29 Sep 2021 build) does not have."""
    from dem_inputs.engine import EngineError, find_lammps

    try:
        engine = find_lammps()
    except EngineError as exc:
        pytest.skip(f"no LAMMPS: {exc}")
    if engine.syntax == "legacy":
        pytest.skip(f"{engine.executable} is LAMMPS {engine.version} (legacy syntax): its "
                    "create_atoms has no 'overlap' keyword, which this deck needs")
    return str(engine.executable)

DECK = """dimension 2
units lj
atom_style sphere
boundary p f p
comm_modify vel yes
region box block 0 8 0 8 -0.5 0.5
create_box 1 box
region fill block 0 8 0.5 7.5 -0.5 0.5
create_atoms 1 random 30 4242 fill overlap 1.0
set type 1 diameter 1.0
set type 1 density 1.0
velocity all create 1.0 87287 loop geom
pair_style gran/hooke/history 1000 NULL 10 NULL 0.5 1
pair_coeff * *
fix 1 all nve/sphere disc
fix 2 all enforce2d
fix w all wall/gran hooke/history 1000 NULL 10 NULL 0.5 1 yplane 0 8
timestep 0.001
dump t all custom 50 atoms.txt id type radius mass x y z vx vy vz
dump_modify t format float %.17g
dump b all custom 50 atoms.bin id type radius mass x y z vx vy vz
run 200
"""


def test_binary_dump_equals_text_dump_of_same_run(tmp_path):
    lmp = _current_lammps()
    (tmp_path / "in.deck").write_text(DECK)
    subprocess.run([lmp, "-in", "in.deck", "-log", "none", "-screen", "none"], cwd=tmp_path,
                   check=True, timeout=60)
    text = list(iter_dump(tmp_path / "atoms.txt"))
    binary = list(iter_dump(tmp_path / "atoms.bin"))
    assert [f.step for f in binary] == [0, 50, 100, 150, 200] == [f.step for f in text]
    for frames in (text, binary):  # the fraction of the file read: frames of about one size
        assert [f.read_fraction for f in frames] == pytest.approx([0.2, 0.4, 0.6, 0.8, 1.0],
                                                                 abs=0.02)
    for t, b in zip(text, binary, strict=True):
        assert b.columns == t.columns and b.boundary == t.boundary == "pp ff pp"
        assert np.array_equal(b.box, t.box)
        assert np.array_equal(b.data, t.data)
    raw = (tmp_path / "atoms.bin").read_bytes()
    (tmp_path / "cut.bin").write_bytes(raw[:-100])
    with pytest.raises(DumpError, match=r"cut.bin: frame step 200: truncated"):
        list(iter_dump(tmp_path / "cut.bin"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert len(list(iter_dump(tmp_path / "atoms.bin"))[2]) == 30


def test_mdanalysis_reader_gives_the_same_frames_as_the_fast_reader(tmp_path):
    pytest.importorskip("MDAnalysis", reason="optional extra 'mda' (pip install MDAnalysis)")
    from coarsegrain.pipeline import coarse_grain
    from coarsegrain.readers_mda import iter_mda_dump
    run = synthetic_run(tmp_path)
    rng = np.random.default_rng(2)
    for p in sorted((run / "dumps").glob("atoms.*")):  # give the grains spins and virials
        fr = next(iter_dump(p))
        fr.data[:, ATOM_COLS.index("omegaz")] = rng.normal(0, 1, len(fr))
        fr.data[:, ATOM_COLS.index("vyy")] = rng.normal(0, 1, len(fr))
        write_text_dump(p, [(fr.step, fr.columns, fr.data, fr.box)])
    files = sorted((run / "dumps").glob("atoms.*"))
    fast = [f for p in files for f in iter_dump(p)]
    mda = [f for p in files for f in iter_mda_dump(p)]
    assert [f.step for f in mda] == [f.step for f in fast] == [100, 200, 300]
    assert [f.read_fraction for f in mda] == [f.read_fraction for f in fast] == [1.0] * 3
    for a, b in zip(fast, mda, strict=True):
        assert np.allclose(b.lengths, a.lengths)
        for c in ATOM_COLS:
            ref = a.col(c) - (a.box["xyz".index(c), 0] if c in "xyz" else 0.0)  # box origin 0
            # positions, velocities in float32: 6e-8 relative to the box
            assert np.allclose(b.col(c), ref, rtol=1e-6, atol=1e-6 * a.lengths.max()), c
    case = {"name": "synth", "geometry": "plane_shear", "dimension": 2,
            "loading": {"wall_velocity": 1.0}}
    t1, _ = coarse_grain([run], case, bins=20)
    t2, _ = coarse_grain([run], case, bins=20, reader="mdanalysis")
    for c in ("rho", "v", "syy", "spin", "syy_virial"):
        assert np.allclose(t2[c], t1[c], rtol=1e-5, atol=1e-6 * np.nanmax(np.abs(t1[c]))), c
    # the 2D grid reads its atom dumps with the chosen reader too
    from coarsegrain.grid2d import grid_fields
    with pytest.warns(UserWarning):
        g1 = grid_fields([run], case, bins_x=4, bins_y=6)[2]
    with pytest.warns(UserWarning):
        g2 = grid_fields([run], case, bins_x=4, bins_y=6, reader="mdanalysis")[2]
    for c in ("rho", "vx", "syy"):
        assert not np.array_equal(g1[c], g2[c]), c  # float32 positions: not the same bits
        assert np.allclose(g2[c], g1[c], rtol=1e-5, atol=1e-6 * np.nanmax(np.abs(g1[c])),
                           equal_nan=True), c
    with pytest.raises(DumpError, match="MDAnalysis cannot read"):
        list(iter_mda_dump(run / "manifest.json"))
