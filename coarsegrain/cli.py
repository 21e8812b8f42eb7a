"""Command line: ``python -m coarsegrain profile DUMP_OR_DIR... --case CASE.yaml --out F.csv``.

A user's own LAMMPS/LIGGGHTS run needs no case file: ``--geometry plane_shear`` and the options
of docs/coarsegrain.md "Your own DEM run" (``--columns``, ``--contacts``, ``--frame``, ...)."""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

from granular_case.case import CaseError, load_case

from . import foreign
from .geometry import PROFILE_GEOMETRIES, profile_geometry
from .kernels import KERNELS
from .readers import READ_AHEAD_FRAMES, READERS, DumpError

# the parser and the checks of the options import only light modules (numpy, yaml); the
# coarse-graining once the options are found good, and pandas / numba only where a command needs
# them (a width scan's summary; a large run's compiled deposits): benchmarks/bench_startup.py


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("inputs", nargs="+", type=Path, metavar="DUMP_OR_DIR",
                   help="dump files (text, .gz, LAMMPS binary) or a (run) directory of dumps")
    p.add_argument("--case", type=Path, help="case YAML (default: case.yaml of the run directory)")
    p.add_argument("--kernel", choices=list(KERNELS), default="gaussian")
    p.add_argument("--bins", type=int, help="number of bins across the gap (default H/0.25)")
    p.add_argument("--skip", type=float, metavar="T",
                   help="discard the first T reduced time units of the measured phase")
    p.add_argument("--skip-strain", type=float, metavar="S",
                   help="discard the first S of strain (wall velocity x time / H); default "
                        "run.transient_strain of the case")
    p.add_argument("--dt", type=float, help="time step, when there is no manifest.json")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--reader", choices=list(READERS), default="fast",
                   help="atom dump reader: fast (default) or mdanalysis (optional MDAnalysis; "
                        "LAMMPS text dumps, float32)")
    p.add_argument("--read-ahead", type=int, default=READ_AHEAD_FRAMES, metavar="N",
                   help="frames read ahead by a second thread while the last one is "
                        f"coarse-grained (fast reader; default {READ_AHEAD_FRAMES}; 0: no "
                        "reading thread)")
    own = p.add_argument_group("your own DEM run (docs/coarsegrain.md)")
    own.add_argument("--geometry", choices=list(PROFILE_GEOMETRIES),
                     help="no case file: the flow geometry (the rest is read from the data)")
    own.add_argument("--dimension", type=int, choices=(2, 3),
                     help="with --geometry: 2 or 3 (default: from the data, 2 if all z equal)")
    own.add_argument("--columns", metavar="NAME=COL,...",
                     help="atom columns in the dump's names, e.g. vxx=c_s[1],...,vyz=c_s[6] "
                          "(or virial=c_s), radius=v_r, fx=f_f[1]")
    own.add_argument("--contacts", choices=foreign.CONTACT_STYLES, default="contract",
                     help="contact dumps as written by: the contract (id1 id2 dx dy dz fx fy "
                          "fz, default), lammps (property/local patom1 patom2 + pair/local dx "
                          "dy dz fx fy fz p1 p2 p3), liggghts (pair/gran/local pos id force)")
    own.add_argument("--contact-columns", metavar="NAME=COL,...",
                     help="contact columns in the dump's names, e.g. id1=c_ids[1],...")
    own.add_argument("--types", metavar="FLOW,LOW,HIGH",
                     help="grain types of the flowing grains, the low wall and the high wall "
                          "(default 1,2,3)")
    own.add_argument("--frame", choices=("wall", "box"), default="wall",
                     help="coordinates from the low wall's centre line (default) or the box's")
    own.add_argument("--span", type=float, nargs=2, metavar=("LO", "HI"),
                     help="the bins' span in the profile coordinate (default: wall to wall)")
    own.add_argument("--velocity-weight", choices=("mass", "number"), default="mass",
                     help="v mass-weighted (default) or number-weighted (as LAMMPS' ave/chunk)")
    own.add_argument("--log", type=Path, help="engine log with the 'timestep' (default: "
                     "log.lammps or log.liggghts beside the dumps), for --skip")
    own.add_argument("--check-frames", type=int, metavar="N",
                     help="frames whose contacts are checked against the atoms (ids, branch "
                     f"vectors, force balance; default {foreign.DEFAULT_CHECK_FRAMES}, none for a "
                     "DEM runner's run directory with its manifest; 0: none)")
    own.add_argument("--force-tolerance", type=float, default=foreign.DEFAULT_FORCE_TOLERANCE,
                     metavar="X", help="largest rms per-grain force mismatch, in units of the rms "
                     f"contact force (default {foreign.DEFAULT_FORCE_TOLERANCE:g})")


class _OneLineParser(argparse.ArgumentParser):
    """argparse errors (unknown option, bad choice, ...) as one line on stderr, exit status 2."""

    def error(self, message: str):
        self.exit(2, f"coarsegrain: error: {self.prog}: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(prog="python -m coarsegrain", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("profile", help="field table (fields.csv + fields.json) from DEM dumps")
    _common(p)
    p.add_argument("--width", type=float, default=1.0,
                   help="kernel width in d: Gaussian standard deviation, Lucy/Heaviside "
                        "half-width (default 1; ~2.5 for a 5 d representative volume)")
    p.add_argument("--out", type=Path, required=True, help="fields.csv (fields.json beside it)")
    s = sub.add_parser("scan-width", help="fields for several kernel widths (one table each), "
                       "all from one pass over the frames")
    _common(s)
    s.add_argument("--widths", type=float, nargs="+", required=True)
    s.add_argument("--out", type=Path, required=True,
                   help="output stem: writes <stem>_w<width>.csv/.json")
    g = sub.add_parser("grid", help="2D fields on a (flow x, gradient y) grid: .npz or .csv")
    _common(g)
    gw = g.add_mutually_exclusive_group()
    gw.add_argument("--width", type=float, default=1.0, help="kernel width in d (as profile)")
    gw.add_argument("--widths", type=float, nargs="+",
                    help="a width scan from one read of the frames: writes <stem>_w<width>"
                         "<suffix> (+ .json) per width and <stem>_summary.csv")
    g.add_argument("--bins-x", type=int, default=40, help="bins along the periodic flow axis")
    g.add_argument("--bins-y", type=int, default=40, help="bins across the gap")
    g.add_argument("--out", type=Path, required=True,
                   help="fields2d.npz (arrays) or fields2d.csv (long format); .json beside it")
    c = sub.add_parser("convert-contacts", help="an engine's contact dumps (--contacts lammps|"
                       "liggghts) written as the contract's (id1 id2 dx dy dz fx fy fz fnx fny fnz"
                       ", gzip text)")
    c.add_argument("inputs", nargs="+", type=Path, metavar="DUMP")
    c.add_argument("--contacts", choices=foreign.CONTACT_STYLES[1:], required=True)
    c.add_argument("--contact-columns", metavar="NAME=COL,...")
    c.add_argument("--out", type=Path, required=True, help="one .dump.gz for all frames")
    return parser


def _case_path(args) -> Path:
    if args.case is not None:
        return args.case
    for p in args.inputs:
        d = p if p.is_dir() else p.parent
        for cand in (d / "case.yaml", d.parent / "case.yaml"):
            if cand.is_file():
                return cand
    where = " ".join(sorted({str(p if p.is_dir() else p.parent) for p in args.inputs}))
    raise DumpError(f"no --case given and no case.yaml in {where} or its parent; give --case "
                    "CASE.yaml, or --geometry NAME for a run of your own")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        for p in args.inputs:  # before looking for a case file beside them
            if not p.exists():
                raise DumpError(f"{p}: no such file or directory")
        if args.command == "convert-contacts":
            return _convert(args)
        if args.bins is not None and args.command == "grid":
            raise DumpError(f"--bins {args.bins}: not a grid option; the grid takes --bins-x "
                            "(flow axis) and --bins-y (gradient axis)")
        if args.bins is not None and args.bins < 1:
            raise DumpError(f"--bins {args.bins}: must be >= 1")
        if args.read_ahead < 0:
            raise DumpError(f"--read-ahead {args.read_ahead}: must be >= 0 frames")
        widths = [args.width] if args.command == "profile" else args.widths
        if args.command != "grid":
            _check_widths(widths, "--width" if args.command == "profile" else "--widths")
        case, own = _case_and_own(args)
        if args.command == "grid":
            return _grid(args, case, own)
        from .pipeline import coarse_grain_widths, write_fields

        # every width from one pass over the frames (the deposits are shared)
        results = _warning_once(lambda: coarse_grain_widths(
            args.inputs, case, kernel=args.kernel, widths=widths, bins=args.bins,
            skip_time=args.skip, skip_strain=args.skip_strain, dt=args.dt,
            show_progress=not args.quiet, reader=args.reader, read_ahead=args.read_ahead,
            own=own, as_dataframe=False, blocks=True))
        done = []
        for w, (table, meta, blocks) in zip(widths, results, strict=True):
            out = args.out if args.command == "profile" else \
                args.out.with_name(f"{args.out.stem}_w{w:g}.csv")
            csv, js = write_fields(table, meta, out, blocks)  # and <stem>_blocks.csv.gz
            h = meta["geometry_measured"]["H"]
            print(f"coarsegrain: wrote {csv} ({meta['coarse_graining']['bins']} bins, "
                  f"{meta['window']['frames']} "
                  f"frames, H = {h if h is None else np.round(h, 4)}) and {js}", file=sys.stderr)
            done.append((w, table, meta))
        if args.command == "scan-width":
            _scan_summary(args.out, done)
    except (DumpError, CaseError, ValueError, OSError) as e:
        print(f"coarsegrain: error: {e}", file=sys.stderr)
        return 2
    return 0


def _warning_once(run):
    """run(), its warnings printed once each (a width scan raises each once per width)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        results = run()
    for msg in dict.fromkeys(str(c.message) for c in caught):
        print(f"coarsegrain: warning: {msg}", file=sys.stderr)
    return results


def _check_widths(widths, flag: str = "--widths") -> None:
    """Before any frame is read: kernel widths distinct and > 0 (``flag``: the option named)."""
    if min(widths) <= 0:
        raise DumpError(f"{flag} {' '.join(map(str, widths))}: must be > 0")
    if len(set(widths)) != len(widths):
        raise DumpError(f"{flag} {' '.join(map(str, widths))}: must be distinct")


def _types(spec: str | None) -> tuple[int, int, int] | None:
    if spec is None:
        return None
    try:
        types = tuple(int(t) for t in spec.split(","))
    except ValueError:
        types = ()
    if len(types) != 3 or len(set(types)) != 3 or min(types) < 1:
        raise DumpError(f"--types {spec}: need three distinct grain types FLOW,LOW,HIGH "
                        "(e.g. 1,2,3)")
    return types


def _case_and_own(args):
    """(case dict, foreign.OwnRun) from the options: the case file, or with --geometry the
    few keys the data give (foreign.case_from_data); the own-run maps and checks."""
    import dataclasses

    if args.check_frames is not None and args.check_frames < 0:
        raise DumpError(f"--check-frames {args.check_frames}: must be >= 0")
    if not args.force_tolerance > 0:
        raise DumpError(f"--force-tolerance {args.force_tolerance}: must be > 0")
    if args.span is not None and not args.span[1] > args.span[0]:
        raise DumpError(f"--span {args.span[0]:g} {args.span[1]:g}: need LO < HI")
    if args.log is not None and not args.log.is_file():
        raise DumpError(f"--log {args.log}: no such file")
    if args.geometry is not None and args.case is not None:
        raise DumpError("give --case or --geometry, not both")
    atom_cols = foreign.parse_columns(args.columns, foreign.ATOM_NAMES, "--columns")
    contact_cols = foreign.parse_columns(args.contact_columns, foreign.CONTACT_NAMES,
                                         "--contact-columns")
    types = _types(args.types)
    geo = profile_geometry(args.geometry) if args.geometry else None
    atom_map = None
    if atom_cols or args.velocity_weight == "number":
        atom_map = foreign.AtomColumns(atom_cols, args.velocity_weight,
                                       types[0] if types else 1)
    if args.geometry is None:
        case = load_case(_case_path(args))
        geo = profile_geometry(case["geometry"])
    if types is not None:
        geo = dataclasses.replace(geo, flowing_type=types[0], low_wall_type=types[1],
                                  high_wall_type=types[2])
    if args.frame == "box":
        geo = dataclasses.replace(geo, origin="box")
    if args.geometry is not None:
        case = _case_from_inputs(args, geo, atom_map)
    contact_map = None
    if args.contacts != "contract" or contact_cols:
        contact_map = foreign.ContactColumns(args.contacts, contact_cols)
    own = foreign.OwnRun(atom_map=atom_map, contact_map=contact_map, geometry=geo,
                         span=tuple(args.span) if args.span else None,
                         check_frames=args.check_frames, force_tolerance=args.force_tolerance,
                         log=args.log, case_free=args.geometry is not None,
                         velocity_weight=args.velocity_weight, frame=args.frame)
    return case, own


def _case_from_inputs(args, geo, atom_map) -> dict:
    """The case of a case-free run, from the first atom frame of the inputs."""
    from .pipeline import _gather
    from .readers import iter_dump

    atom_files, _, _ = _gather(list(args.inputs))
    first = next(iter(iter_dump(atom_files[0])), None)
    if first is None:
        raise DumpError(f"{atom_files[0]}: no frames")
    if atom_map is not None:
        first = atom_map(first)
    first.require(("type", "x", "y", "vx", "vy"))
    return foreign.case_from_data(args.geometry, first, args.dimension, geo)


def _convert(args) -> int:
    """convert-contacts: every frame of the inputs in the contract's columns, one gzip file
    (written whole or not at all: granular_case.io.atomic_write)."""
    from granular_case.io import atomic_write

    from .readers import iter_frames

    cmap = foreign.ContactColumns(args.contacts, foreign.parse_columns(
        args.contact_columns, foreign.CONTACT_NAMES, "--contact-columns"))
    if not str(args.out).endswith(".gz"):
        raise DumpError(f"--out {args.out}: must end in .dump.gz (gzip text)")
    counts = {"frames": 0, "rows": 0, "columns": "-"}

    def write(fh) -> None:
        for frame in iter_frames(args.inputs):
            if frame.kind != "local":
                raise DumpError(f"{frame.source}: frame step {frame.step}: a per-atom dump where "
                                "a dump local of contacts was expected")
            out = cmap(frame)
            fh.write(f"ITEM: TIMESTEP\n{out.step}\nITEM: NUMBER OF ENTRIES\n{len(out)}\n"
                     f"ITEM: BOX BOUNDS {out.boundary}\n")
            fh.write("".join(f"{lo:.16e} {hi:.16e}\n" for lo, hi in out.box))
            fh.write("ITEM: ENTRIES " + " ".join(out.columns) + "\n")
            if len(out):
                np.savetxt(fh, out.data, fmt=["%d", "%d"] + ["%.12g"] * (len(out.columns) - 2))
            counts["frames"] += 1
            counts["rows"] += len(out)
            counts["columns"] = " ".join(out.columns)

    atomic_write(args.out, write, gzip_level=6)
    print(f"coarsegrain: wrote {args.out} ({counts['frames']} frames, {counts['rows']} contacts, "
          f"columns {counts['columns']})", file=sys.stderr)
    return 0


def _grid(args, case, own=None) -> int:
    from .grid2d import GRID_SUFFIXES, grid_block_file, grid_fields_widths, write_grid

    out = Path(args.out)
    if out.suffix not in GRID_SUFFIXES:  # before reading any frame
        raise DumpError(f"--out {args.out}: must end in {' or '.join(GRID_SUFFIXES)}")
    widths = args.widths or [args.width]
    _check_widths(widths, "--widths" if args.widths else "--width")
    results = _warning_once(lambda: grid_fields_widths(
        args.inputs, case, kernel=args.kernel, widths=widths, bins_x=args.bins_x,
        bins_y=args.bins_y, skip_time=args.skip, skip_strain=args.skip_strain, dt=args.dt,
        show_progress=not args.quiet, reader=args.reader, read_ahead=args.read_ahead, own=own,
        blocks=True))
    done = []
    for w, (xc, yc, fields, meta, x_avg, blocks) in zip(widths, results, strict=True):
        path = out if args.widths is None else out.with_name(f"{out.stem}_w{w:g}{out.suffix}")
        path, js = write_grid(path, xc, yc, fields, meta, axes=tuple(meta["axes"]),
                              blocks=blocks)
        print(f"coarsegrain: wrote {path} ({len(xc)} x {len(yc)} bins, {meta['frames']} "
              f"frames), {js} and {grid_block_file(path).name} ({meta['blocks']} blocks)",
              file=sys.stderr)
        done.append((w, yc, x_avg, meta))
    if args.widths is not None:
        _grid_scan_summary(out, done)
    return 0


def _grid_scan_summary(out: Path, done) -> None:
    """<stem>_summary.csv for a grid width scan: interior means of the x-averaged fields."""
    from .scan import grid_summary_columns, x_averaged_table

    meta = done[0][3]
    coord = meta["axes"][1]
    tables = [x_averaged_table(coord, yc, x_avg) for _, yc, x_avg, _ in done]
    columns = grid_summary_columns(meta["axes"], list(tables[0]))
    margin = max(3.0, max(m["cutoff"] for _, _, _, m in done))
    _report_scan(out.with_name(f"{out.stem}_summary.csv"), tables, [w for w, *_ in done], coord,
                 tuple(meta["span_y"]), margin, columns, "x-averaged ")


def _scan_summary(stem: Path, done) -> None:
    """<stem>_summary.csv: interior means per width; prints where they stop depending on w."""
    from .scan import SUMMARY_COLUMNS

    cg = done[0][2]["coarse_graining"]
    margin = max(3.0, max(m["coarse_graining"]["cutoff"] for _, _, m in done))
    _report_scan(stem.with_name(f"{stem.stem}_summary.csv"), [t for _, t, _ in done],
                 [w for w, _, _ in done], cg["coordinate"], tuple(cg["span"]), margin,
                 SUMMARY_COLUMNS, "")


SUMMARY_FLOAT_FORMAT = "%.8g"  # a width scan's summary: in its CSV
SUMMARY_PRINT_FORMAT = "%.4g"  # and printed


def _report_scan(out: Path, tables, widths, coord, span, margin, columns, what) -> None:
    """Write the width summary of ``tables`` to ``out`` and print it with its plateau."""
    from granular_case.io import atomic_write, write_table_csv

    from .scan import plateau_width, summary_text, width_summary

    summary = width_summary(tables, widths, coord, span, margin, columns)
    atomic_write(out, lambda f: write_table_csv(f, summary, SUMMARY_FLOAT_FORMAT))
    print(f"interior (>= {margin:g} d from the span ends) {what}means per width, {out}:")
    print(summary_text(summary, SUMMARY_PRINT_FORMAT))
    if not (summary["bins"] > 0).any():
        print(f"no interior bins: the span [{span[0]:.4g}, {span[1]:.4g}] is within {margin:g} d "
              "of its ends everywhere (max(3 d, the widest support)); no plateau can be judged: "
              "use narrower widths or a wider span")
        return
    plateau, per = plateau_width(summary, columns)
    cols = ", ".join(f"{c} {'-' if v is None else f'{v:g}'}" for c, v in per.items())
    if plateau is None:
        print(f"no plateau: the interior means still change by more than their errors "
              f"(per column: {cols})")
    else:
        print(f"fields stop depending on w from w = {plateau:g} (per column: {cols})")
