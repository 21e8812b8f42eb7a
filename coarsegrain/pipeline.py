"""From dumps to a field table: window, accumulator, bins, writing fields.csv and fields.json."""

from __future__ import annotations

import copy
import json
import math
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granular_case.io import atomic_write, write_json, write_table_csv

from .foreign import DEFAULT_CHECK_FRAMES, FrameChecks, OwnRun, time_step, units_string
from .geometry import profile_geometry
from .kernels import make_kernel
from .measured import geometry_measured
from .profile import ProfileAccumulator
from .progress import ReadProgress
from .readers import DumpError, dump_files, iter_atom_dump, iter_dump, run_frames

DEFAULT_BIN_SPACING = 0.25  # in grain diameters


@dataclass
class Window:
    """Steps that are averaged: start_step <= step <= end_step."""

    start_step: int
    end_step: int | None
    skipped_from: int | None = None  # the measured phase's first step, before --skip
    source: str | None = None  # what set the start: --skip, --skip-strain, ... (make_window)

    def __call__(self, step: int) -> bool:
        return step >= self.start_step and (self.end_step is None or step <= self.end_step)


def read_manifest(path: Path) -> dict:
    try:
        man = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise DumpError(f"{path}: cannot read manifest: {e}") from None
    if man.get("status") != "complete":
        raise DumpError(f"{path}: status is {man.get('status')!r}, not 'complete': "
                        "not a finished run")
    for key in ("dt", "measured_phase"):
        if key not in man:
            raise DumpError(f"{path}: missing key '{key}'")
    return man


def make_window(manifest: dict | None, case: dict, skip_time: float | None,
                skip_strain: float | None, dt: float | None, first_step: int) -> Window:
    """Averaging window from the manifest's measured phase, less the transient to skip."""
    if skip_time is not None and skip_strain is not None:
        raise DumpError("give --skip or --skip-strain, not both")
    phase = (manifest or {}).get("measured_phase", {})
    start = int(phase.get("start_step", first_step))
    end = phase.get("end_step")
    dt = dt if dt is not None else (manifest or {}).get("dt")
    source = "--skip" if skip_time is not None else "--skip-strain"
    if skip_strain is None and skip_time is None:
        skip_strain = case.get("run", {}).get("transient_strain")
        source = "run.transient_strain"
    steady = (manifest or {}).get("steady_state") or {}
    if skip_strain is None and skip_time is None and steady.get("start_step") is not None:
        return Window(max(start, int(steady["start_step"])), None if end is None else int(end),
                      start, "steady_state.start_step")  # docs/coarsegrain.md: precedence
    skip_steps = 0
    if skip_time is not None or skip_strain is not None:
        if dt is None:
            raise DumpError("--skip/--skip-strain need the time step: no manifest.json found; "
                            "give --dt")
        if skip_strain is not None:
            vel = (manifest or {}).get("wall_velocity",
                                       case.get("loading", {}).get("wall_velocity"))
            height = (manifest or {}).get("H_nominal", case.get("domain", {}).get("H"))
            if not vel or not height:
                raise DumpError("--skip-strain needs wall_velocity and H_nominal (manifest) or "
                                "loading.wall_velocity and domain.H (case)")
            skip_time = skip_strain * height / abs(vel)
        skip_steps = int(math.ceil(skip_time / dt - 1e-9))
    return Window(start + skip_steps, None if end is None else int(end), start,
                  source if skip_steps else None)


def flag_steady_state(window_meta: dict, window: Window, manifest: dict | None) -> None:
    """Copy the run's steady-state verdict into fields.json's window; warn when it is not steady
    or when the window starts before the detected steady state (docs/dem.md "Steady state")."""
    window_meta["start_source"] = window.source
    steady = (manifest or {}).get("steady_state")
    if not steady:
        return
    window_meta["steady"] = steady.get("steady")
    window_meta["steady_start_step"] = steady.get("start_step")
    if steady.get("steady") is False:
        window_meta["steady_reason"] = steady.get("reason")
        warnings.warn(f"the run is not steady ({steady.get('reason')}): averaged anyway",
                      stacklevel=3)
    elif steady.get("start_step") is not None and window.start_step < steady["start_step"]:
        warnings.warn(f"window starts at step {window.start_step} ({window.source}), before the "
                      f"detected steady state at step {steady['start_step']}", stacklevel=3)


def _gather(inputs: list[Path]) -> tuple[list[Path], list[Path], Path | None]:
    """(atom files, contact files, run directory or None) from files and directories."""
    atoms, contacts, run_dir = [], [], None
    for p in inputs:
        if p.is_dir():
            a, c = dump_files(p)
            atoms += a
            contacts += c
            run_dir = p if (p / "dumps").is_dir() else p.parent
        elif p.is_file():
            kind = next(iter(iter_dump(p, keep=lambda s: False)), None)
            if kind is None:
                raise DumpError(f"{p}: empty dump file")
            (atoms if kind.kind == "atoms" else contacts).append(p)
            if p.parent.name == "dumps":
                run_dir = p.parent.parent
        else:
            raise DumpError(f"{p}: no such file or directory")
    if not atoms:
        raise DumpError(f"{' '.join(map(str, inputs))}: no per-atom dumps among the inputs")
    return atoms, contacts, run_dir


def coarse_grain(inputs: list[Path], case: dict, *, kernel: str = "gaussian", width: float = 1.0,
                 **options):
    """Coarse-grain dumps of one case; returns (table DataFrame, metadata dict). Options as
    :func:`coarse_grain_widths` (bins, skip_time, skip_strain, dt, manifest, show_progress,
    reader, read_ahead, own, as_dataframe)."""
    return coarse_grain_widths(inputs, case, kernel=kernel, widths=[width], **options)[0]


def coarse_grain_widths(inputs: list[Path], case: dict, *, kernel: str = "gaussian",
                        widths: list[float], bins: int | None = None,
                        skip_time: float | None = None, skip_strain: float | None = None,
                        dt: float | None = None, manifest: dict | None = None,
                        show_progress: bool = False, reader: str = "fast",
                        read_ahead: int | None = None, own: OwnRun | None = None,
                        as_dataframe: bool = True, blocks: bool = False):
    """Coarse-grain dumps of one case for each kernel width of ``widths`` in ONE pass over the
    frames (the deposits are shared, see :class:`.profile.ProfileAccumulator`); returns
    [(table DataFrame, metadata dict)] in the order of ``widths``. ``reader``: ``fast`` or
    ``mdanalysis`` for the atom dumps (readers.iter_atom_dump); ``read_ahead``: frames read
    ahead by a second thread (:func:`.readers.run_frames`; default 2, 0: read in this
    thread). ``own``: a user's own run (:class:`.foreign.OwnRun`: the engines' column names,
    grain types, box frame, bins' span, the first frames' checks; default: those checks only).
    ``as_dataframe=False``: each table as a dict of columns (name -> array, in the table's
    order), what :func:`write_fields` writes without importing pandas (the command line's).
    ``blocks``: each item is (table, metadata, block table), the block table the fields' values
    in every time block (:func:`block_table`; :func:`write_fields` writes it beside the table)."""
    own = own or OwnRun()
    geo = own.geometry or profile_geometry(case["geometry"])
    dim = int(case.get("dimension", 2))
    widths = [float(w) for w in widths]
    if not widths or len(set(widths)) != len(widths):
        raise ValueError(f"widths {widths}: need one or more distinct kernel widths")
    kerns = [make_kernel(kernel, w) for w in widths]
    atom_files, contact_files, run_dir = _gather([Path(p) for p in inputs])
    if manifest is None and run_dir is not None and (run_dir / "manifest.json").is_file():
        manifest = read_manifest(run_dir / "manifest.json")
    if not contact_files:
        warnings.warn("no contact dumps: stress from per-atom virial binning if the dumps have "
                      "it (approximate near walls), else no stress fields", stacklevel=2)
    first = next(iter(iter_atom_dump(atom_files[0], keep=lambda s: False, reader=reader)), None)
    if first is None:
        raise DumpError(f"{atom_files[0]}: no frames")
    dt_source = "--dt" if dt is not None else None
    wants_dt = skip_time is not None or skip_strain is not None or own.case_free or \
        own.log is not None or case.get("run", {}).get("transient_strain") is not None
    if dt is None and (manifest or {}).get("dt") is None and wants_dt:
        dt, dt_source = time_step(atom_files, own.log)  # dump ITEM: TIME or the engine's log
    elif dt is None:
        dt_source = "manifest.json"
    window = make_window(manifest, case, skip_time, skip_strain, dt, first.step)
    acc = None
    nchecks = own.check_frames
    if nchecks is None:  # a DEM runner's run directory has had its force balance checked
        nchecks = 0 if manifest is not None else DEFAULT_CHECK_FRAMES
    checks = FrameChecks(dim, geo.flowing_type, nchecks, own.force_tolerance)
    frames = run_frames(atom_files, contact_files, window, reader, read_ahead,
                        atom_map=own.atom_map, contact_map=own.contact_map)
    for atoms, contacts in ReadProgress(atom_files, show_progress).track(frames):
        checks(atoms, contacts)  # the first frames: ids, branch vectors, force balance
        if acc is None:
            acc = _accumulator(atoms, geo, kerns, dim)
        acc.add(atoms, contacts)
    if acc is None:
        raise DumpError(f"no frames between steps {window.start_step} and {window.end_step} "
                        f"in {atom_files[0].parent}")
    if not acc.have_contacts and not acc.have_virial:
        warnings.warn("neither contact dumps nor per-atom virial columns: stress fields, p, tau, "
                      "mu, I and g are left out", stacklevel=2)
    if acc.edge_frames:
        lo, hi = acc.lo_edge_mean, acc.hi_edge_mean
    elif geo.origin == "axis":
        raise DumpError(f"{atom_files[0]}: {geo.name}: no inner (type {geo.low_wall_type}) and "
                        f"outer (type {geo.high_wall_type}) wall grains to bound the profile")
    else:
        ax = geo.coords(dim).gradient_axis
        lo, hi = 0.0, float(first.box[ax, 1] - first.box[ax, 0])
        if geo.origin == "box":
            lo, hi = float(first.box[ax, 0]), float(first.box[ax, 1])
    if own.span is not None:
        lo, hi = (float(v) for v in own.span)
    span = hi - lo
    nbins = bins or max(1, int(round(span / DEFAULT_BIN_SPACING)))
    centres = lo + (np.arange(nbins) + 0.5) * span / nbins
    common = {"subgrid_spacing": acc.grid.spacing, "quadrature_max_segment": acc.quadrature_dy,
              "short_segment_rule": "2-point Gauss-Legendre",
              "coordinate": geo.coordinate, "origin": ORIGINS[geo.origin], "span": [lo, hi],
              "coordinates": geo.coords(dim).name, "flowing_type": geo.flowing_type,
              "stress_source": "contact" if acc.have_contacts else
              ("virial" if acc.have_virial else None),
              "grain_diameter": acc.grain_d, "rho_s": acc.rho_s,
              "kinetic_stress": "fluctuations about the time-averaged coarse-grained velocity "
              "(per block)"}
    if len(widths) > 1:
        common["one_pass_widths"] = widths  # the deposits these fields share
    meta = {
        "window": {"start": None, "end": None, "frames": acc.sums.frames,
                   "start_step": acc.first_step, "end_step": acc.last_step},
        "units": units_string(acc.grain_d, acc.rho_s, dim, own.case_free),
        "inputs": {"atoms": [str(p) for p in atom_files[:1]] + (["..."] if len(atom_files) > 1
                                                                 else []),
                   "atom_files": len(atom_files), "contact_files": len(contact_files)},
        "checks": checks.summary(),
        "velocity_weight": own.velocity_weight,
        "time_step": {"dt": dt, "source": dt_source},
    }
    dt_ = dt if dt is not None else (manifest or {}).get("dt")
    if dt_source == "manifest.json":
        meta["time_step"]["dt"] = dt_
    if dt_ is not None:
        origin = window.skipped_from if window.skipped_from is not None else acc.first_step
        meta["window"]["start"] = (acc.first_step - origin) * dt_
        meta["window"]["end"] = (acc.last_step - origin) * dt_
        meta["window"]["time_origin"] = "start of the measured phase"
    flag_steady_state(meta["window"], window, manifest)
    out = []
    for kern in kerns:
        mean, err, block_info, per_block = acc.fields(centres, kern, with_blocks=True)
        cg = {"kernel": kern.name, "width": kern.width, "bins": nbins, "cutoff": kern.cutoff,
              **common, **block_info}
        if len(widths) > 1:  # the nodes its point fields and its CDF part were read on
            cg["point_spacing"], cg["cdf_spacing"] = acc.read_spacings(kern)
        table = _table(geo.coordinate, centres, mean, err)
        measured = geometry_measured(geo.name, case, table, geo.coordinate, (lo, hi),
                                     acc.wall_v_mean, manifest)
        if as_dataframe:
            import pandas as pd

            table = pd.DataFrame(table)
        item = (table, {"case": case, "coarse_graining": cg, **copy.deepcopy(meta),
                        "geometry_measured": measured})
        if blocks:
            item += (block_table(geo.coordinate, centres, per_block),)
        out.append(item)
    return out


ORIGINS = {"low_wall": "mean centre line of the low-wall grains (type 2)",
           "centre": "half way between the wall grains' centre lines (types 2 and 3)",
           "axis": "cell axis (box centre in x, y)",
           "box": "the box's own coordinates (no shift)"}


def _accumulator(atoms, geo, kern, dim) -> ProfileAccumulator:
    """Accumulator whose sub-grid covers the first frame's span, with room for walls to move
    (``kern``: a kernel or a list of them, as ProfileAccumulator)."""
    co = geo.coords(dim)
    fr = co.frame(atoms, dim)
    shift, lo, hi = geo.edges(fr.q, atoms.col("type"), atoms.col("radius"))
    ax = co.gradient_axis
    if lo is None:  # no walls: the box (Cartesian)
        lo = min(0.0, float(atoms.box[ax, 0] - shift))
    if hi is None:
        hi = float(atoms.box[ax, 1] - shift)
        margin = 0.0
    else:
        margin = max(2.0, 0.1 * (hi - lo))  # room for the pressure-servo wall to move
    if geo.origin != "low_wall":
        lo -= margin
    return ProfileAccumulator(geo, kern, dim, grid_lo=lo, grid_hi=hi + margin)


FIRST_COLUMNS = ["phi", "v", "p", "tau", "mu", "gamma_dot", "I", "g", "rho"]


def _table(coord: str, centres, mean: dict, err: dict) -> dict[str, np.ndarray]:
    """The field table's columns in order: the coordinate, the fields (FIRST_COLUMNS first),
    their errors."""
    names = [c for c in FIRST_COLUMNS if c in mean] + [c for c in mean if c not in FIRST_COLUMNS]
    data = {coord: np.asarray(centres, dtype=float)}
    data.update({c: np.asarray(mean[c]) for c in names})
    data.update({f"{c}_err": np.asarray(err[c]) for c in names})
    return data


FLOAT_FORMAT = "%.10g"  # the field table's numbers: 10 significant digits, NaN an empty field


def write_fields(table, meta: dict, out: str | Path, blocks: dict | None = None
                 ) -> tuple[Path, Path]:
    """Write ``out`` (CSV: :func:`granular_case.io.write_table_csv`, :data:`FLOAT_FORMAT`) and
    the JSON of the same stem beside it, each via a temporary name; ``table``: a dict of columns
    or a DataFrame. ``blocks``: the block table (:func:`block_table`), written first as
    ``<stem>_blocks.csv.gz`` (:func:`write_block_table`) and declared in the JSON's
    ``coarse_graining.block_values``; the field table is the same with or without it."""
    out = Path(out)
    js = out.with_suffix(".json")
    if blocks is not None:
        meta = copy.copy(meta)
        meta["coarse_graining"] = dict(meta["coarse_graining"],
                                       block_values=write_block_table(blocks, out, meta))
    atomic_write(out, lambda f: write_table_csv(f, table, FLOAT_FORMAT))
    write_json(js, meta)
    return out, js


# the fields whose values in every time block are written beside the table (those the
# calibration resamples and whose covariance it estimates: continuum.field_profiles)
BLOCK_FIELDS = ("v", "gamma_dot", "p", "tau", "mu", "I", "g", "phi", "dv")


def block_table(coord: str, centres, per_block: dict) -> dict[str, np.ndarray]:
    """Columns ``block`` (0 .. blocks - 1), the coordinate and the :data:`BLOCK_FIELDS` that
    ``per_block`` (name -> (blocks, bins): each time block's fields, as ProfileAccumulator.fields
    with_blocks gives them) holds; block-major rows (block 0's bins in the table's order, then
    block 1's, ...)."""
    centres = np.asarray(centres, dtype=float)
    names = [c for c in BLOCK_FIELDS if c in per_block]
    nblocks = per_block[names[0]].shape[0] if names else 0
    data = {"block": np.repeat(np.arange(nblocks), centres.size),
            coord: np.tile(centres, nblocks)}
    data.update({c: np.asarray(per_block[c], dtype=float).reshape(-1) for c in names})
    return data


def block_file(out: str | Path) -> Path:
    """Where the block table of the field table ``out`` goes: ``<stem>_blocks.csv.gz``."""
    out = Path(out)
    return out.with_name(f"{out.stem}_blocks.csv.gz")


def write_gzip_table(path: str | Path, table: dict) -> Path:
    """``table`` (a dict of columns) as gzip CSV in the field table's number format
    (:data:`FLOAT_FORMAT`), gzip header time 0 (the same bytes for the same data), whole or not
    at all (:func:`granular_case.io.atomic_write`)."""
    import gzip
    import io

    def write(fh) -> None:
        with gzip.GzipFile(fileobj=fh, mode="wb", mtime=0) as gz, \
                io.TextIOWrapper(gz, encoding="utf-8", newline="") as text:
            write_table_csv(text, table, FLOAT_FORMAT)

    return atomic_write(path, write, binary=True)


def write_block_table(blocks: dict, out: str | Path, meta: dict) -> dict:
    """Write the block table beside the field table ``out`` (gzip CSV, the table's number format,
    gzip header time 0: the same bytes for the same data) whole or not at all; returns its
    declaration for fields.json's ``coarse_graining.block_values``: ``file`` (name, beside
    the table), ``n_blocks``, ``block_frames``, ``fields``, ``rows``."""
    path = write_gzip_table(block_file(out), blocks)
    names = [c for c in blocks if c not in ("block",)][1:]
    cg = meta.get("coarse_graining", {})
    return {"file": path.name, "n_blocks": int(cg.get("blocks", 0)),
            "block_frames": cg.get("block_frames"), "fields": names,
            "rows": "block-major: block 0's bins in the table's order, then block 1's, ..."}


def log(msg: str) -> None:
    print(f"coarsegrain: {msg}", file=sys.stderr)
