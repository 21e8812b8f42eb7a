"""Width scan summary (coarsegrain/scan.py, ``scan-width``): interior means and plateau width."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from test_coarsegrain import PLANE, atoms_frame, contacts_frame, synthetic_run

from coarsegrain import deposit
from coarsegrain.cli import main
from coarsegrain.kernels import make_kernel
from coarsegrain.profile import (
    SUBGRID_PER_WIDTH,
    ProfileAccumulator,
    SubGrid,
    coarsened,
    exact_point_sum,
    restrict,
)
from coarsegrain.scan import plateau_width, width_summary

pytestmark = pytest.mark.filterwarnings("ignore:averaging window")


def synthetic_table(w, y):
    """Fields whose interior means approach a limit as exp(-2 w): known plateau."""
    dev = np.exp(-2 * w)
    return pd.DataFrame({
        "y": y, "phi": 0.8 - 0.1 * dev + 0 * y, "phi_err": np.full_like(y, 0.002),
        "gamma_dot": 0.08 * (1 + dev) + 0.001 * np.sin(y), "gamma_dot_err": np.full_like(y, 0.001),
        "mu": 0.35 + 0.2 * dev + 0 * y, "mu_err": np.full_like(y, 0.01),
        "I": 0.05 + 0.1 * dev + 0 * y, "I_err": np.full_like(y, 0.001),
    })


def test_width_summary_interior_means_and_plateau():
    y = np.arange(0.125, 12, 0.25)
    widths = [0.25, 0.5, 1.0, 1.5, 2.0, 2.5]
    tables = [synthetic_table(w, y) for w in widths]
    s = width_summary(tables, widths, "y", (0.0, 12.0), margin=3.0)
    inner = (y >= 3) & (y <= 9)
    assert list(s["bins"]) == [inner.sum()] * len(widths)
    dev = np.exp(-2 * np.array(widths))
    assert np.allclose(s["mu"], 0.35 + 0.2 * dev, rtol=1e-12)
    assert np.allclose(s["gamma_dot"], 0.08 * (1 + dev) + 0.001 * np.sin(y[inner]).mean())
    assert np.allclose(s["mu_err"], 0.01) and np.allclose(s["I_err"], 0.001)
    plateau, per = plateau_width(s)
    # |m(w_j) - m(w_k)| < sqrt(2) e for all j > k: dev(w_k) - dev(2.5) < sqrt(2) e / amplitude
    # e.g. mu: 0.2 (dev(1.5) - dev(2.5)) = 0.0086 < sqrt(2) 0.01, 0.2 (dev(1) - dev(1.5)) > it
    lim = {"phi": (0.1, 0.002), "gamma_dot": (0.08, 0.001), "mu": (0.2, 0.01), "I": (0.1, 0.001)}
    for c, (amp, e) in lim.items():
        ok = [k for k in range(len(widths) - 1)
              if np.all(amp * (dev[k] - dev[k + 1:]) < np.sqrt(2) * e)]
        assert per[c] == widths[ok[0]], c
    assert per == {"phi": 2.0, "gamma_dot": 2.0, "mu": 1.5, "I": 2.0}
    assert plateau == 2.0
    # not converged when the widest widths still disagree
    s["mu"][s["width"] == 2.5] += 0.1
    assert plateau_width(s)[0] is None


def test_summary_csv_and_printout_equal_pandas_byte_for_byte():
    """The width summary's CSV (granular_case.io.write_table_csv, %.8g) and printout
    (scan.summary_text, %.4g) are what pandas' to_csv(index=False, float_format="%.8g") and
    to_string(index=False, float_format=lambda x: f"{x:.4g}") write: on the summary of the
    synthetic tables (given as DataFrames or as dicts of columns: the same summary) and on random
    tables with NaN, +-inf, -0, integral floats, tiny and huge exponents and integer columns."""
    import io

    from coarsegrain.cli import SUMMARY_FLOAT_FORMAT, SUMMARY_PRINT_FORMAT
    from coarsegrain.scan import summary_text
    from granular_case.io import write_table_csv

    def check(columns):
        frame = pd.DataFrame(columns)
        buf = io.StringIO()
        write_table_csv(buf, columns, SUMMARY_FLOAT_FORMAT)
        assert buf.getvalue() == frame.to_csv(index=False, float_format="%.8g")
        assert summary_text(columns, SUMMARY_PRINT_FORMAT) == frame.to_string(
            index=False, float_format=lambda x: f"{x:.4g}")

    y = np.arange(0.125, 12, 0.25)
    widths = [0.25, 0.5, 1.0, 2.0]
    frames = [synthetic_table(w, y) for w in widths]
    summary = width_summary(frames, widths, "y", (0.0, 12.0), margin=3.0)
    from_dicts = width_summary([{c: t[c].to_numpy() for c in t} for t in frames], widths, "y",
                               (0.0, 12.0), margin=3.0)
    assert list(summary) == ["width", "bins", "phi", "phi_err", "gamma_dot", "gamma_dot_err",
                             "mu", "mu_err", "I", "I_err"] == list(from_dicts)
    assert all(np.array_equal(summary[c], from_dicts[c]) for c in summary)
    assert summary["bins"].dtype.kind == "i"
    check(summary)
    check(width_summary(frames, widths, "y", (0.0, 12.0), margin=7.0))  # no bins: NaN rows
    rng = np.random.default_rng(3)
    for _ in range(300):
        rows, columns = int(rng.integers(1, 6)), {}
        for k in range(int(rng.integers(1, 7))):
            if rng.uniform() < 0.3:
                column = rng.integers(-(10 ** rng.integers(1, 8)), 10 ** rng.integers(1, 8), rows)
            else:
                column = rng.normal(size=rows) * 10.0 ** rng.integers(-15, 15, rows)
                pick = rng.uniform(size=rows)
                column[pick < 0.15] = np.nan
                column[(pick > 0.15) & (pick < 0.2)] = np.inf
                column[(pick > 0.2) & (pick < 0.25)] = -np.inf
                column[(pick > 0.25) & (pick < 0.3)] = -0.0
                column[pick > 0.8] = np.round(column[pick > 0.8])
            name = ["width", "bins", "phi_err", "gamma_dot", "I"][k % 5] + "_x" * (k // 5)
            columns[name] = column
        check(columns)


def test_cli_scan_width_writes_summary(tmp_path, capsys):
    run = synthetic_run(tmp_path)
    stem = tmp_path / "out" / "scan"
    assert main(["scan-width", str(run), "--widths", "0.5", "1", "--out", str(stem),
                 "--bins", "40", "--quiet"]) == 0
    summary = pd.read_csv(tmp_path / "out" / "scan_summary.csv")
    assert list(summary["width"]) == [0.5, 1.0]
    assert {"phi", "phi_err", "gamma_dot", "mu", "I", "I_err", "bins"} <= set(summary.columns)
    t = pd.read_csv(tmp_path / "out" / "scan_w1.csv")
    inner = t[(t["y"] >= 3) & (t["y"] <= 7)]
    assert summary["phi"].iloc[1] == pytest.approx(inner["phi"].mean(), rel=1e-7)
    out = capsys.readouterr().out
    # the synthetic frames are identical (static grains): errors 0, so the interior means of
    # w = 0.5 and 1 differ by more than their errors in every column: no plateau, pinned
    assert (summary["phi_err"] < 1e-12).all() and (summary["phi"].diff().abs().iloc[1] > 1e-3)
    assert out.splitlines()[-1] == ("no plateau: the interior means still change by more than "
                                    "their errors (per column: phi -, gamma_dot -, mu -, I -)")
    # one pass for both widths: the finest width's table is the one `profile` writes alone
    meta = json.loads((tmp_path / "out" / "scan_w1.json").read_text())
    cg = meta["coarse_graining"]
    assert cg["one_pass_widths"] == [0.5, 1.0]
    # w = 1 reads its point fields on every 2nd node of the w = 0.5 sub-grid, its CDF on all
    assert cg["cdf_spacing"] == pytest.approx(cg["subgrid_spacing"]) == pytest.approx(0.5 / 20)
    assert cg["point_spacing"] == pytest.approx(2 * cg["cdf_spacing"])
    # wide kernels on a 10 d gap: no bin is 6 d (the support 3 w) from both walls
    assert main(["scan-width", str(run), "--widths", "1.5", "2", "--out", str(stem) + "_wide",
                 "--bins", "40", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "no interior bins" in text and "stop depending" not in text
    assert list(pd.read_csv(tmp_path / "out" / "scan_wide_summary.csv")["bins"]) == [0, 0]
    assert meta["coarse_graining"]["subgrid_spacing"] == pytest.approx(0.5 / SUBGRID_PER_WIDTH)
    assert main(["profile", str(run), "--width", "0.5", "--out", str(tmp_path / "p.csv"),
                 "--bins", "40", "--quiet"]) == 0
    alone, shared = pd.read_csv(tmp_path / "p.csv"), pd.read_csv(tmp_path / "out" / "scan_w0.5.csv")
    assert list(alone.columns) == list(shared.columns)
    # (the bins beyond the walls have p = 0 up to roundoff, where mu = tau / p is roundoff too)
    ok = alone["p"].abs() > 1e-9 * alone["p"].abs().max()
    assert ok.sum() > 30
    assert np.allclose(alone[ok].to_numpy(), shared[ok].to_numpy(), rtol=1e-8, atol=1e-12,
                       equal_nan=True)
    assert main(["scan-width", str(run), "--widths", "1", "1", "--out", str(stem)]) == 2


# ------------------------------------------------------------- one pass for several widths

def _random_frames(n=600, frames=3, seed=11):
    """Grains with walls and velocities, contacts on both routes (point quadrature and CDF)."""
    rng = np.random.default_rng(seed)
    y = rng.uniform(2, 18, n)
    y[:40], y[40:80] = rng.uniform(1.9, 2.1, 40), rng.uniform(17.9, 18.1, 40)  # wall rows
    types = np.ones(n)
    types[:40], types[40:80] = 2, 3
    id1 = np.arange(1, n + 1)
    id2 = id1 % n + 1
    d = rng.normal(0, 0.9, (n, 2))
    f = rng.normal(0, 1.0, (n, 2))
    out = [(atoms_frame(y, vx=0.05 * y + rng.normal(0, 0.1, n), vy=rng.normal(0, 0.1, n),
                        types=types, step=s, radius=rng.uniform(0.4, 0.6, n)),
            contacts_frame(id1, id2, d, f, s)) for s in range(frames)]
    return out, y, id1, d, f


@pytest.mark.parametrize("name, widths", [("gaussian", (0.5, 1.0, 2.5)), ("lucy", (1.0, 2.0)),
                                          ("heaviside", (0.5, 1.5))])
def test_one_pass_widths_equal_exact_kernel_sums(name, widths):
    """One accumulator for several widths: its sub-grid is the finest width's (h = w_min / 20),
    its point-quadrature threshold the smallest. The finest width's fields equal its own pass to
    roundoff; every width's density equals the exact kernel sums, and its contact stress the
    exact line integrals, as closely as a pass of its own does."""
    frames, y, id1, d, f = _random_frames()
    kernels = [make_kernel(name, w) for w in widths]
    bins = np.linspace(3, 13, 41)
    shared = ProfileAccumulator(PLANE, kernels, 2, grid_lo=0, grid_hi=20)
    assert shared.grid.spacing == pytest.approx(min(widths) / SUBGRID_PER_WIDTH)
    for a, c in frames:
        shared.add(a, c)
    y0 = y - y[:40].mean()  # origin: the low-wall (type 2) centre line
    y1 = y0[id1 - 1]
    m = np.pi / 4  # atoms_frame's default mass
    flowing = np.ones(len(y), bool)
    flowing[:80] = False
    for i, k in enumerate(kernels):
        one = ProfileAccumulator(PLANE, k, 2, grid_lo=0, grid_hi=20)
        for a, c in frames:
            one.add(a, c)
        (ms, es, _), (mo, eo, _) = shared.fields(bins, k), one.fields(bins)
        if i == 0:  # the finest: the same deposits
            for key in mo:
                assert np.allclose(ms[key], mo[key], rtol=1e-9, atol=1e-12, equal_nan=True), key
                assert np.allclose(es[key], eo[key], rtol=1e-9, atol=1e-12, equal_nan=True), key
        rho = exact_point_sum(k, bins, y0[flowing], np.full(flowing.sum(), m)) / 10.0
        seg = k.segment(bins[:, None], (y1 - d[:, 1])[None, :], y1[None, :])
        syy = seg @ (f[:, 1] * d[:, 1]) / 10.0
        err = {}
        for tag, mean in (("shared", ms), ("own", mo)):
            err[tag] = (np.abs(mean["rho"] - rho).max() / rho.max(),
                        np.abs(mean["syy_contact"] - syy).max() / np.abs(syy).max())
        # a pass of its own: the sub-grid's interpolation error (the box kernel's point
        # deposits: its steps read through hats of width h, O(h))
        bound = (0.05, 0.02) if name == "heaviside" else (1e-3, 3e-3)
        print(name, k.width, {t: tuple(f"{x:.2e}" for x in v) for t, v in err.items()})
        assert err["own"][0] < bound[0] and err["own"][1] < bound[1], (k.width, err)
        # the shared pass: the density as close as its own pass (the same or finer nodes); the
        # contact stress too (the segments between the finest kernel's quadrature threshold and
        # its own go through the CDF, read on the finest nodes: 1.6x its own pass's error for
        # Gaussian 2.5 when the CDF was read on the coarse nodes; now 0.18x)
        assert err["shared"][0] <= 1.1 * err["own"][0] + 1e-12, (k.width, err)
        assert err["shared"][1] <= 1.1 * err["own"][1] + 1e-12, (k.width, err)
    with pytest.raises(ValueError, match="not one of this accumulator's kernels"):
        shared.fields(bins, make_kernel(name, 1.7))


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("every, first", [(2, 0), (3, 2), (5, 1), (5, 4)])
def test_restriction_equals_depositing_on_the_coarse_sub_grid(every, first, compiled):
    """A wider kernel of a one-pass scan reads the deposits restricted onto every m-th node
    (from node ``first``): exactly the deposits made on that coarser sub-grid (positions on it;
    CDF deposits below it are clipped to its first node alike)."""
    if compiled and not deposit.HAVE_NUMBA:
        pytest.skip("numba not installed")
    rng = np.random.default_rng(every)
    fine = SubGrid(-1.3, 0.05, 401)
    coarse = coarsened(fine, every, first)
    assert coarse.spacing == pytest.approx(every * fine.spacing) and coarse.end >= fine.end
    assert coarse.origin == pytest.approx(fine.nodes[first])
    pos = np.concatenate([rng.uniform(coarse.origin, fine.end, 500), fine.nodes[first::7]])
    w = rng.normal(size=(len(pos), 3))
    for clip in (False, True):
        got = restrict(fine.deposit(pos, w, clip=clip), every, first, compiled)
        assert got.shape == (coarse.size, 3)
        assert np.allclose(got, coarse.deposit(pos, w, clip=clip), rtol=0, atol=1e-12)
    # below the coarse sub-grid: a clipped (CDF) deposit lands on its first node
    low = np.array([fine.origin - 1.0, fine.nodes[max(first - 1, 0)]])
    got = restrict(fine.deposit(low, np.ones((2, 1)), clip=True), every, first, compiled)
    assert got[0, 0] == pytest.approx(2.0) and np.allclose(got[1:], 0.0)


def test_scan_summary_imports_no_pandas(tmp_path):
    """The width summary (its CSV, printout and plateau) of tables of columns imports no pandas
    (a scan of binary dumps then imports none: text dumps bring pandas' C parser)."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    code = f"""
import sys
from pathlib import Path
import numpy as np
from coarsegrain.cli import _report_scan
y = np.arange(0.125, 12, 0.25)
tables = [{{"y": y, "phi": 0.8 - 0.1 * np.exp(-2 * w) + 0 * y, "phi_err": 0.01 + 0 * y}}
          for w in (0.5, 1.0, 2.0)]
_report_scan(Path({str(tmp_path / "s.csv")!r}), tables, [0.5, 1.0, 2.0], "y", (0.0, 12.0), 3.0,
             ("phi",), "")
print("pandas" in sys.modules)
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**__import__("os").environ, "PYTHONPATH": str(root)}, check=True)
    lines = done.stdout.splitlines()
    assert lines[-1] == "False", done.stdout + done.stderr
    assert lines[-2] == "fields stop depending on w from w = 1 (per column: phi 1)"
    summary = pd.read_csv(tmp_path / "s.csv")
    assert list(summary.columns) == ["width", "bins", "phi", "phi_err"]
    assert list(summary["bins"]) == [24] * 3  # y = 3.125 .. 8.875
