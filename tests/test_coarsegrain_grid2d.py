"""2D (x, y) grids (coarsegrain/grid2d.py): exact product-kernel sums, mass, x-average = 1D."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from test_coarsegrain import CONTACT_COLS, atoms_frame, contacts_frame, synthetic_run

from coarsegrain.cli import main
from coarsegrain.geometry import profile_geometry
from coarsegrain.grid2d import GridAccumulator
from coarsegrain.kernels import make_kernel
from coarsegrain.profile import ProfileAccumulator

PLANE = profile_geometry("plane_shear")
LX = 10.0
pytestmark = pytest.mark.filterwarnings("ignore:averaging window")


def grains(n=800, seed=5):
    rng = np.random.default_rng(seed)
    y = rng.uniform(2, 18, n)
    x = rng.uniform(0, LX, n)
    m = rng.uniform(0.5, 1.5, n)
    vx, vy = 0.1 * y + rng.normal(0, 0.05, n), rng.normal(0, 0.05, n)
    return x, y, m, vx, vy


def exact_2d(kernel, xc, yc, x, y, w):
    """sum_i w_i psi(x_b - x_i) psi(y_b - y_i), x wrapped with period LX (direct, O(N bins))."""
    u = xc[:, None] - x[None, :]
    u -= LX * np.round(u / LX)
    return np.einsum("ai,bi,i->ab", kernel.value(u), kernel.value(yc[:, None] - y[None, :]), w)


@pytest.mark.parametrize("name,width", [("gaussian", 1.0), ("lucy", 1.5), ("heaviside", 0.7)])
def test_grid_fields_equal_exact_product_kernel_sums(name, width):
    x, y, m, vx, vy = grains()
    k = make_kernel(name, width)
    xc = (np.arange(20) + 0.5) * LX / 20
    yc = np.linspace(0.5, 19.5, 39)
    acc = GridAccumulator(PLANE, k, 2, xc, yc)
    acc.add(atoms_frame(y, vx, vy, mass=m, x=x, lx=LX), None)
    out = acc.fields()
    rho = exact_2d(k, xc, yc, x, y, m)
    assert np.allclose(out["rho"], rho, rtol=1e-12, atol=1e-14)
    ok = rho > 1e-3 * rho.max()
    jx = exact_2d(k, xc, yc, x, y, m * vx)
    assert np.allclose(out["vx"][ok], (jx / rho)[ok], rtol=1e-11)
    kyy = exact_2d(k, xc, yc, x, y, m * vy * vy)
    jy = exact_2d(k, xc, yc, x, y, m * vy)
    assert np.allclose(out["syy_kinetic"][ok], (kyy - jy * jy / rho)[ok], rtol=1e-9, atol=1e-14)


def test_grid_mass_integral_and_periodic_wrap():
    x, y, m, vx, vy = grains()
    x[:50] = 0.05  # grains at the periodic seam: their kernel wraps to x ~ LX
    k = make_kernel("lucy", 1.0)  # C2-smooth: the rectangle rule on 0.05-bins is exact to 1e-6
    xc = (np.arange(200) + 0.5) * LX / 200
    yc = np.arange(0.0, 20.0, 0.05) + 0.025
    acc = GridAccumulator(PLANE, k, 2, xc, yc)
    acc.add(atoms_frame(y, vx, vy, mass=m, x=x, lx=LX), None)
    out = acc.fields()
    assert out["rho"].sum() * 0.05 * 0.05 == pytest.approx(m.sum(), rel=1e-6)
    assert out["phi"].sum() * 0.05**2 == pytest.approx(len(m) * np.pi * 0.25, rel=1e-6)
    # the seam grains: as much weight within 1 of x = LX as within 1 of x = 0 (by symmetry)
    seam = out["n"][:, (yc > 2) & (yc < 18)]
    assert seam[-19:].sum() > 0.3 * seam[:21].sum()


def test_x_average_of_grid_equals_1d_profile_with_contacts():
    x, y, m, vx, vy = grains(600)
    rng = np.random.default_rng(9)
    n = len(y)
    i1 = np.tile(np.arange(1, n + 1), 2)  # pairs (i, i + 1) and (i, i + 2): each once
    i2 = (i1 - 1 + np.repeat([1, 2], n)) % n + 1
    d = rng.normal(0, 0.6, (2 * n, 2))
    f = rng.normal(0, 1.0, (2 * n, 2))
    frame = atoms_frame(y, vx, vy, mass=m, x=x, lx=LX)
    cont = contacts_frame(i1, i2, d, f)
    k = make_kernel("gaussian", 1.0)
    xc = (np.arange(25) + 0.5) * LX / 25
    yc = np.linspace(4.0, 16.0, 25)
    acc = GridAccumulator(PLANE, k, 2, xc, yc)
    acc.add(frame, cont)
    grid = acc.fields()
    prof = ProfileAccumulator(PLANE, k, 2, grid_lo=0.0, grid_hi=20.0)
    prof.add(frame, cont)
    mean, _, _ = prof.fields(yc)
    # x-average of psi(x) psi(y) over the period = psi(y) / LX: the 1D densities (1D: sub-grid
    # error ~3e-4 for the cut Gaussian, docs/coarsegrain.md)
    for f2, f1 in (("rho", "rho"), ("phi", "phi"), ("n", "n")):
        assert np.allclose(grid[f2].mean(axis=0), mean[f1], rtol=5e-4), f2
    jx = (grid["rho"] * grid["vx"]).mean(axis=0)
    assert np.allclose(jx / grid["rho"].mean(axis=0), mean["v"], rtol=5e-4)
    # contact stress, each route against the exact line integral of psi along the branches:
    # the profile's sub-grid deposits (Gauss-Legendre / CDF) within 1e-3 of the largest value (5e-4
    # at h = w/20 for this one frame of 1200 random contacts), the grid's 5-point
    # Gauss-Legendre on the branch within 2e-3 (1.2e-3: branches across the cut at 3w)
    y1 = y[i1 - 1]
    seg = k.segment(yc[:, None], (y1 - d[:, 1])[None, :], y1[None, :])
    for a, comp in enumerate("xy"):
        for b, comp2 in enumerate("xy"):
            exact = seg @ (f[:, a] * d[:, b]) / LX
            tol = 1e-3 * np.abs(exact).max()
            key = f"s{comp}{comp2}_contact"
            assert np.abs(grid[key].mean(axis=0) - exact).max() < 2 * tol, key
            assert np.abs(mean[key] - exact).max() < tol, key


def test_cli_grid_npz_and_csv(tmp_path, capsys):
    run = synthetic_run(tmp_path)
    out = tmp_path / "g" / "fields2d.npz"
    assert main(["grid", str(run), "--bins-x", "8", "--bins-y", "10", "--out", str(out),
                 "--quiet"]) == 0
    with np.load(out) as z:
        assert z["x"].shape == (8,) and z["y"].shape == (10,) and z["rho"].shape == (8, 10)
        assert z["y"][-1] == pytest.approx(10 - 0.5)
        assert "syy" in z and "vx" in z
    assert out.with_suffix(".json").is_file()
    csv = tmp_path / "g" / "fields2d.csv"
    assert main(["grid", str(run), "--bins-x", "8", "--bins-y", "10", "--out", str(csv)]) == 0
    table = pd.read_csv(csv)
    assert len(table) == 80 and {"x", "y", "rho", "vx", "syy", "p"} <= set(table.columns)
    with np.load(out) as z:  # the CSV is byte for byte what the former pandas writer wrote
        gx, gy = np.meshgrid(z["x"], z["y"], indexing="ij")
        fields = {k: z[k].ravel() for k in z.files if k not in ("x", "y")}
    old = pd.DataFrame({"x": gx.ravel(), "y": gy.ravel(), **fields})
    assert list(table.columns) == list(old.columns)
    assert csv.read_text() == old.to_csv(index=False, float_format="%.10g")
    capsys.readouterr()
    assert main(["grid", str(run), "--out", str(tmp_path / "g.txt")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "g.txt" in err[0]
    assert main(["grid", str(run), "--bins", "10", "--out", str(out)]) == 2  # not ignored
    assert "--bins-x" in capsys.readouterr().err
    assert CONTACT_COLS[0] == "id1"


def _frames(count, n=500):
    """Independent synthetic frames, each with its own random grains (seeds 100, 101, ...)."""
    out = []
    for seed in range(count):
        x, y, m, vx, vy = grains(n, seed=100 + seed)
        out.append(atoms_frame(y, vx, vy, mass=m, x=x, lx=LX, step=seed))
    return out


def test_grid_errors_are_the_scatter_of_the_block_fields():
    """<field>_err = std(block fields, ddof 1) / sqrt(blocks), each block's fields derived from
    its own frames (here: separate accumulators over the same frames), ratios (vx) included;
    the x-averaged profiles' errors are the scatter of the blocks' x-means."""
    k = make_kernel("gaussian", 1.0)
    xc = (np.arange(10) + 0.5) * LX / 10
    yc = np.linspace(3, 17, 15)
    frames = _frames(40)
    acc = GridAccumulator(PLANE, k, 2, xc, yc)
    for f in frames:
        acc.add(f, None)
    out = acc.fields()
    length, nb = acc.block_info["block_frames"], acc.block_info["blocks"]
    assert nb >= 5 and length * nb <= 40
    per_block = []
    for b in range(nb):
        one = GridAccumulator(PLANE, k, 2, xc, yc)
        for f in frames[b * length:(b + 1) * length]:
            one.add(f, None)
        with pytest.warns(UserWarning, match="fewer than 5 blocks"):
            per_block.append(one.fields())
    for name in ("rho", "vx", "syy_kinetic"):
        blocks = np.stack([p[name] for p in per_block])
        expected = blocks.std(axis=0, ddof=1) / np.sqrt(nb)
        assert np.allclose(out[f"{name}_err"], expected, rtol=1e-10, atol=1e-15), name
        # x_averages: the x-mean and the standard error of the blocks' x-means
        mean, err = acc.x_averages[name]
        assert np.allclose(mean, out[name].mean(axis=0), rtol=1e-12), name
        x_means = blocks.mean(axis=1)
        assert np.allclose(err, x_means.std(axis=0, ddof=1) / np.sqrt(nb), rtol=1e-10,
                           atol=1e-15), name
        # 10 bins over LX = 10 with w = 1: the x-mean's error is well below a bin's
        assert np.median(err / out[f"{name}_err"].mean(axis=0)) < 0.7, name
    # with_blocks: the same fields and every field in every block, those of the block's own
    # frames
    again, blocks = acc.fields(with_blocks=True)
    assert set(again) == set(out)
    assert list(blocks) == [k for k in out if not k.endswith("_err")] and "phi" in blocks
    for name, values in blocks.items():
        assert values.shape == (nb, 10, 15), name
        np.testing.assert_allclose(values, np.stack([p[name] for p in per_block]),
                                   rtol=1e-12, err_msg=name)


def test_grid_errors_match_the_frame_scatter_of_independent_frames():
    """Independent frames: the block error of rho is the frames' scatter / sqrt(frames) (tau_int
    0.5), to the sampling error of a standard deviation from ~20 blocks (mean over bins)."""
    k = make_kernel("lucy", 1.5)
    xc = (np.arange(10) + 0.5) * LX / 10
    yc = np.linspace(4, 16, 13)
    frames = _frames(80, n=300)
    acc = GridAccumulator(PLANE, k, 2, xc, yc)
    single = []
    for f in frames:
        acc.add(f, None)
        one = GridAccumulator(PLANE, k, 2, xc, yc)
        one.add(f, None)
        with pytest.warns(UserWarning):
            single.append(one.fields()["rho"])
    out = acc.fields()
    assert acc.block_info["tau_int_frames"] < 1.0
    direct = np.std(single, axis=0, ddof=1) / np.sqrt(len(frames))
    ratio = out["rho_err"] / direct
    print("rho_err / direct:", ratio.mean().round(3), "blocks", acc.block_info)
    assert 0.85 < ratio.mean() < 1.15
    assert np.allclose(out["rho"], np.mean(single, axis=0), rtol=1e-12)


def test_grid_width_scan_in_one_pass_equals_a_run_per_width(tmp_path):
    """One read of the frames for several widths: every width's fields are those of its own
    run (the shared points and weights do not mix the kernels)."""
    from coarsegrain.grid2d import grid_fields, grid_fields_widths

    run = synthetic_run(tmp_path, steps=(100, 200, 300, 400, 500, 600))
    case = {"name": "synth", "geometry": "plane_shear", "dimension": 2,
            "domain": {"H": 10}, "loading": {"pressure": 1.0, "wall_velocity": 1.0}}
    widths = [0.6, 1.0, 1.4]
    with pytest.warns(UserWarning):
        scan = grid_fields_widths([run], case, widths=widths, bins_x=6, bins_y=12)
    for w, (xc, yc, fields, meta, x_avg) in zip(widths, scan, strict=True):
        with pytest.warns(UserWarning):
            xc1, yc1, own, meta1 = grid_fields([run], case, width=w, bins_x=6, bins_y=12)
        assert np.array_equal(xc, xc1) and np.array_equal(yc, yc1)
        assert set(fields) == set(own) and "sxy" in fields
        for name in fields:
            assert np.array_equal(fields[name], own[name], equal_nan=True), (w, name)
        assert meta["width"] == w and meta["one_pass_widths"] == widths
        assert np.allclose(x_avg["rho"][0], fields["rho"].mean(axis=0), rtol=1e-12)
        assert "one_pass_widths" not in meta1
    # the kernels do differ: the narrowest and the widest density differ somewhere
    assert np.abs(scan[0][2]["rho"] - scan[-1][2]["rho"]).max() > 1e-3


def test_cli_grid_width_scan_writes_each_width_and_the_summary(tmp_path, capsys):
    import json

    run = synthetic_run(tmp_path, steps=(100, 200, 300, 400, 500, 600))
    out = tmp_path / "g" / "grid.csv"
    assert main(["grid", str(run), "--bins-x", "6", "--bins-y", "12", "--widths", "0.5", "1",
                 "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    # identical synthetic frames: errors 0 and the x-averaged means differ between the widths
    assert text.splitlines()[-1] == ("no plateau: the interior means still change by more than "
                                     "their errors (per column: phi -, vx -, p -, sxy -)")
    summary = pd.read_csv(tmp_path / "g" / "grid_summary.csv")
    assert list(summary["width"]) == [0.5, 1.0]
    assert {"phi", "phi_err", "vx", "p", "sxy", "bins"} <= set(summary.columns)
    meta = json.loads((tmp_path / "g" / "grid_w1.json").read_text())
    assert meta["one_pass_widths"] == [0.5, 1.0] and meta["span_y"] == [0.0, 10.0]
    t = pd.read_csv(tmp_path / "g" / "grid_w1.csv")  # long format: x-mean by hand
    margin = 3.0  # max(3 d, the widest cutoff 3 w = 3)
    prof = t.groupby("y")["phi"].mean()
    inner = prof[(prof.index >= margin) & (prof.index <= 10 - margin)]
    assert summary["bins"].iloc[1] == len(inner) > 0
    assert summary["phi"].iloc[1] == pytest.approx(inner.mean(), rel=1e-7)
    assert not (tmp_path / "g" / "grid.csv").exists()
    capsys.readouterr()
    assert main(["grid", str(run), "--widths", "1", "1", "--out", str(out)]) == 2
    assert "distinct" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # --width and --widths together: argparse refuses
        main(["grid", str(run), "--width", "1", "--widths", "1", "2", "--out", str(out)])


def test_grid_refuses_bad_contacts_like_the_profile():
    """Unknown ids (either grain) and a pair listed twice stop the frame, naming the file and
    step (the profiles' check, profile.checked_contact_rows)."""
    from coarsegrain.readers import DumpError

    x, y, m, vx, vy = grains(50)
    atoms = atoms_frame(y, vx, vy, mass=m, x=x, lx=LX, step=7)
    d, f = np.full((2, 2), 0.3), np.ones((2, 2))
    k = make_kernel("gaussian", 1.0)
    xc, yc = (np.arange(4) + 0.5) * LX / 4, np.linspace(3, 17, 5)
    for id1, id2, what in (([1, 2], [2, 99], "not in"), ([1, 2], [2, 1], "listed twice")):
        acc = GridAccumulator(PLANE, k, 2, xc, yc)
        with pytest.raises(DumpError, match=f"synthetic: frame step 7: .*{what}"):
            acc.add(atoms, contacts_frame(np.array(id1), np.array(id2), d, f, 7))
        assert acc.frames == 0


def _load_json(path):
    import json

    return json.loads(path.read_text())


def test_grid_block_values_on_a_real_run(tiny_plane_shear_run, tmp_path):
    """``grid`` writes each time block's fields beside the grid (``<stem>_blocks.npz``: arrays
    block_<field> (blocks, bins_x, bins_y); ``<stem>_blocks.csv.gz``: long format, block-major,
    x-major), declared in the JSON's ``block_values``, on a real DEM run: the blocks' scatter
    sd / sqrt(blocks) is the grid's <field>_err, the blocks' mean of phi (a block-linear field:
    each block's phi is its frames' mean sum) is the grid's phi where the blocks hold every
    frame of the window, and the grid file is the one written without blocks."""
    from coarsegrain.grid2d import grid_fields_widths, write_grid
    from continuum.case import load_case

    bins = ["--bins-x", "6", "--bins-y", "8"]
    npz = tmp_path / "g" / "f.npz"
    assert main(["grid", str(tiny_plane_shear_run), *bins, "--out", str(npz), "--quiet"]) == 0
    meta = _load_json(npz.with_suffix(".json"))
    declared = meta["block_values"]
    nb = meta["blocks"]
    assert declared["file"] == "f_blocks.npz" and declared["n_blocks"] == nb >= 5
    assert declared["block_frames"] == meta["block_frames"]
    # the fixture's window (14 frames) is 7 whole blocks of 2: no trailing partial block
    assert nb * meta["block_frames"] == meta["frames"]
    with np.load(npz) as z:
        grid = {k: z[k] for k in z.files}
    fields = [k for k in grid if k not in ("x", "y") and not k.endswith("_err")]
    assert declared["fields"] == fields and {"p", "phi", "vx"} <= set(fields)
    with np.load(tmp_path / "g" / declared["file"]) as z:
        assert sorted(z.files) == sorted([f"block_{k}" for k in fields] + ["x", "y"])
        assert np.array_equal(z["x"], grid["x"]) and np.array_equal(z["y"], grid["y"])
        blocks = {k: z[f"block_{k}"] for k in declared["fields"]}
    for name, values in blocks.items():
        assert values.shape == (nb, 6, 8), name
        se = values.std(axis=0, ddof=1) / np.sqrt(nb)
        np.testing.assert_allclose(se, grid[f"{name}_err"], rtol=1e-12, err_msg=name)
        assert (grid[f"{name}_err"] > 1e-3 * np.abs(grid[name]).max()).all(), name  # real noise
    np.testing.assert_allclose(blocks["phi"].mean(axis=0), grid["phi"], rtol=1e-12)
    # p holds the kinetic stress K - j j / rho, not linear in the sums: close, not equal
    assert 0 < np.abs(blocks["p"].mean(axis=0) - grid["p"]).max() < grid["p_err"].max()

    # the CSV: long format, the grid's number format; the same values as the npz
    csv = tmp_path / "g" / "f.csv"
    assert main(["grid", str(tiny_plane_shear_run), *bins, "--out", str(csv), "--quiet"]) == 0
    meta_csv = _load_json(csv.with_suffix(".json"))
    assert meta_csv["block_values"]["file"] == "f_blocks.csv.gz"
    assert meta_csv["block_values"]["n_blocks"] == nb
    back = pd.read_csv(tmp_path / "g" / "f_blocks.csv.gz")
    table = pd.read_csv(csv)
    assert list(back.columns) == ["block", "x", "y", *fields] and len(back) == nb * 48
    assert np.array_equal(back["block"].to_numpy(), np.repeat(np.arange(nb), 48))
    for b in (0, nb - 1):  # every block's rows in the grid's (x-major) order
        rows = back[back["block"] == b]
        assert np.array_equal(rows[["x", "y"]].to_numpy(), table[["x", "y"]].to_numpy())
    for name in fields:
        per_block = back[name].to_numpy().reshape(nb, 48)
        np.testing.assert_allclose(per_block, blocks[name].reshape(nb, 48), rtol=1e-9)
        se = per_block.std(axis=0, ddof=1) / np.sqrt(nb)
        np.testing.assert_allclose(se, table[f"{name}_err"].to_numpy(), rtol=1e-7,
                                   err_msg=name)

    # without blocks: the same grid (CSV byte for byte; npz array for array: its zip entries
    # carry the time they were written) and no block_values
    case = load_case(tiny_plane_shear_run / "case.yaml")
    with pytest.warns(UserWarning):
        [(xc, yc, fields, plain_meta, _)] = grid_fields_widths([tiny_plane_shear_run], case,
                                                              bins_x=6, bins_y=8)
    axes = tuple(plain_meta["axes"])
    plain = tmp_path / "plain"
    write_grid(plain / "f.csv", xc, yc, fields, plain_meta, axes)
    write_grid(plain / "f.npz", xc, yc, fields, plain_meta, axes)
    assert (plain / "f.csv").read_bytes() == csv.read_bytes()
    with np.load(plain / "f.npz") as z:
        assert z.files == list(grid)
        for k in z.files:
            assert z[k].dtype == grid[k].dtype and np.array_equal(z[k], grid[k], equal_nan=True)
    assert sorted(p.name for p in plain.iterdir()) == ["f.csv", "f.json", "f.npz"]
    assert "block_values" not in _load_json(plain / "f.json")


def test_grid_blocks_for_every_width_and_whole_or_not_at_all(tmp_path, monkeypatch, capsys):
    """A width scan writes every width's block values (each its own width's errors); a block
    file that fails half-way leaves neither it, nor the grid, nor its JSON."""
    import json

    import coarsegrain.pipeline as pipeline

    run = synthetic_run(tmp_path, steps=tuple(range(100, 2100, 100)), jitter=0.3)
    manifest = _load_json(run / "manifest.json")
    manifest["measured_phase"]["end_step"] = 2000
    (run / "manifest.json").write_text(json.dumps(manifest))
    out = tmp_path / "g" / "grid.csv"
    assert main(["grid", str(run), "--bins-x", "4", "--bins-y", "10", "--widths", "0.6", "1.2",
                 "--out", str(out), "--quiet"]) == 0
    errs, checked = [], {}
    for w in ("0.6", "1.2"):
        meta = _load_json(tmp_path / "g" / f"grid_w{w}.json")
        declared, nb = meta["block_values"], meta["blocks"]
        assert declared["file"] == f"grid_w{w}_blocks.csv.gz" and declared["n_blocks"] == nb >= 5
        back = pd.read_csv(tmp_path / "g" / declared["file"])
        table = pd.read_csv(tmp_path / "g" / f"grid_w{w}.csv")
        assert back["block"].max() == nb - 1 and len(back) == nb * 40
        for name in declared["fields"]:
            se = back[name].to_numpy().reshape(nb, 40).std(axis=0, ddof=1) / np.sqrt(nb)
            err = table[f"{name}_err"].to_numpy()
            # (the grains do not move, only their vx jitter: phi's block values differ by
            # round-off; p's by the kinetic stress)
            ok = err > 1e-9 * np.abs(table[name]).max()
            np.testing.assert_allclose(se[ok], err[ok], rtol=1e-7, err_msg=f"{w} {name}")
            checked[w, name] = ok.sum()
        errs.append(table["p_err"].to_numpy())
    assert checked["0.6", "p"] >= 20 and checked["1.2", "p"] >= 20
    assert np.nanmax(np.abs(errs[0] - errs[1])) > 1e-3 * np.nanmax(errs[0])  # widths differ

    def half_then_fail(fh, table, fmt):
        fh.write("block,x,y\n0,")
        raise OSError("disk full")

    monkeypatch.setattr(pipeline, "write_table_csv", half_then_fail)
    broken = tmp_path / "broken" / "grid.csv"
    capsys.readouterr()
    assert main(["grid", str(run), "--bins-x", "4", "--bins-y", "10", "--out", str(broken),
                 "--quiet"]) == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == "coarsegrain: error: disk full"
    assert list(broken.parent.iterdir()) == []  # no block file, grid, JSON or .partial
