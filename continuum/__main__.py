"""Command line of the continuum stage: ``python -m continuum <subcommand> ...``.

One pair of functions per subcommand: ``add_<name>_arguments(parser)``, here, and
``run_<name>(args) -> int`` in the module that does the work (:data:`SUBCOMMANDS`): ``solve``
here, ``calibrate`` in :mod:`continuum.calibration`, ``compare`` and ``summarize`` in
:mod:`continuum.compare`, ``hstop`` and ``evolve`` in :mod:`continuum.cli_dynamic`. The parsers
import only light modules (:mod:`continuum.options`, the case contract) and check what can be
checked without the work (input files present, numbers in range), so that ``--help`` and bad
arguments cost no numpy, scipy or pandas import; the module of the subcommand is imported when
it runs. Every error on bad input is one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
from pathlib import Path

from continuum.options import (
    A_BOUNDS,
    BULK_WALL_MARGIN,
    DEFAULT_FORM,
    DEFAULT_LAW,
    DEFAULT_METHOD,
    DEFAULT_NODES,
    FORMS,
    HSTOP_NODES,
    INVERSE_DRIVE,
    LAWS,
    METHODS,
    MODELS,
    RATE_FLOOR,
    RELAX_DT,
    RELAX_GROWTH,
    RELAX_MAX_STEPS,
    RELAX_T0,
    RELAX_TOL,
    XI_NOISE_REPLICAS,
    XI_SIGNIFICANCE,
    XI_WALL_MARGIN,
    XI_WINDOW,
)
from granular_case.case import GEOMETRIES, CaseError, load_case, validate_case

_CALIBRATION_KEYS = ("mu_s", "b", "mu_2", "I_0", "A")


# --- checks of argument values (argparse types: a bad value is argparse's one-line error) ------

def input_file(value: str) -> str:
    """An input file that exists."""
    if not Path(value).is_file():
        raise argparse.ArgumentTypeError(f"{value}: no such file")
    return value


def _at_least(low: int):
    def check(value: str) -> int:
        try:
            number = int(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{value!r}: not an integer") from None
        if number < low:
            raise argparse.ArgumentTypeError(f"{number}: must be >= {low}")
        return number

    check.__name__ = f"integer >= {low}"
    return check


def _above(low: float = 0.0, closed: bool = False, allow_inf: bool = False):
    """A float > low (>= low with ``closed``), finite unless ``allow_inf``."""
    def check(value: str) -> float:
        try:
            number = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{value!r}: not a number") from None
        if not ((number >= low if closed else number > low)
                and (allow_inf or math.isfinite(number))):
            raise argparse.ArgumentTypeError(f"{number:g}: must be {'>=' if closed else '>'} "
                                             f"{low:g}")
        return number

    check.__name__ = "number"
    return check


NODES = _at_least(3)


# --- solve -------------------------------------------------------------------------------------

def add_solve_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("case", type=input_file, help="case YAML file")
    parser.add_argument("-o", "--out", required=True,
                        help="profile CSV (a JSON of the same stem beside)")
    parser.add_argument("--model", choices=MODELS, default="nonlocal")
    parser.add_argument("--nodes", type=NODES, default=DEFAULT_NODES, help="grid nodes (>= 3)")
    parser.add_argument("--calibration", type=input_file,
                        help="calibration JSON overriding mu_s, b | mu_2, I_0, A")
    parser.add_argument("--dem-fields", type=input_file,
                        help="DEM field table whose JSON gives geometry_measured")
    parser.add_argument("--drive", choices=DRIVES, default="wall",
                        help="with --dem-fields: drive by the measured wall speed (wall), the "
                        "measured wall shear stress (stress) or the near-wall DEM velocities "
                        "(near_wall)")
    parser.add_argument("--static-ok", action="store_true",
                        help="where the model has no flowing steady state (a stress or gravity "
                        "load below mu_s everywhere) write the static profile (v = 0) with "
                        "solver.static true instead of refusing")


def _read_json(path: str | Path, what: str) -> dict:
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except OSError as exc:
        raise CaseError(f"{path}: cannot read {what} ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise CaseError(
            f"{path}: {what} is not valid JSON ({exc.msg}, line {exc.lineno})"
        ) from None
    if not isinstance(data, dict):
        raise CaseError(f"{path}: {what} must be a JSON object")
    return data


def apply_calibration(case: dict, calibration: dict, source: str = "calibration") -> dict:
    """The case with material mu_s, b (or mu_2, I_0) and A taken from a calibration mapping."""
    found = {k: calibration[k] for k in _CALIBRATION_KEYS if calibration.get(k) is not None}
    if "mu_s" not in found or not ("b" in found or {"mu_2", "I_0"} <= set(found)):
        raise CaseError(f"{source}: needs keys 'mu_s' and 'b' (or 'mu_2' and 'I_0'); "
                        f"found {sorted(found) or 'none'}")
    case = copy.deepcopy(case)
    material = case.setdefault("material", {})
    for law_key in ("b", "mu_2", "I_0"):  # the calibration's law replaces the case's
        material.pop(law_key, None)
    material.update(found)
    return validate_case(case, source)


# what drives the solved flow when it is given the DEM's fields (--drive, docs/workflow.md)
DRIVES = ("wall", "stress", "near_wall")
# the inverse fit's drives (continuum.xi_inverse): "fitted" fits each case's drive with A
INVERSE_DRIVES = ("fitted", *DRIVES)
# the measured key that replaces the case's velocity drive, per wall-driven geometry
VELOCITY_DRIVE = {"plane_shear": "wall_velocity", "shear_gravity": "wall_velocity",
                   "annular_shear": "wall_omega"}
_NEEDS_PHI = ("shear_gravity", "vertical_chute", "inclined_chute")


def read_geometry_measured(fields_path: str | Path) -> tuple[dict, Path]:
    """``geometry_measured`` of a DEM field table's JSON (coarsegrain.measured) and its path."""
    meta_path = Path(fields_path).with_suffix(".json")
    measured = _read_json(meta_path, "DEM field-table metadata").get("geometry_measured")
    if not isinstance(measured, dict) or not measured:
        raise CaseError(f"{meta_path}: missing key 'geometry_measured' (e.g. {{\"H\": ..., "
                        "\"wall_velocity\": ...}})")
    return measured, meta_path


def _measured(measured: dict, key: str, meta_path: Path, why: str) -> float:
    value = measured.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CaseError(f"{meta_path}: missing key 'geometry_measured.{key}' ({why})")
    return float(value)


def apply_dem_geometry(case: dict, fields_path: str | Path, drive: str = "wall") -> dict:
    """The case as the DEM run measured it (``geometry_measured`` of the field table's JSON).

    * The gap: the geometry's domain keys found in ``geometry_measured`` (H, r_inner/r_outer, W)
      replace the case's.
    * ``material.phi`` (the geometries with gravity): the measured ``phi``, the solid fraction
      whose weight loads the flow (coarsegrain.measured), unless the case gives one.
    * The drive of a wall-driven flow, by ``drive``: ``wall`` = the measured wall speed
      (``wall_velocity``; annular ``wall_omega``); ``stress`` = stress control by the measured
      wall shear stress (``loading.shear_stress`` = ``wall_shear_stress``: the model is not
      blamed for the slip on the walls); ``near_wall`` = velocity control by the velocity
      difference of the DEM flow next to the two walls (v_near_high - v_near_low, annular as
      angular velocities), the profile then shifted by the near-wall velocity of the fixed wall
      (:func:`near_wall_shift`). Gravity-driven flows have no drive to replace; ``stress`` is an
      error for them, ``near_wall`` only shifts by the slip on the walls.
    """
    if drive not in DRIVES:
        raise CaseError(f"--drive {drive!r}: must be one of {', '.join(DRIVES)}")
    measured, meta_path = read_geometry_measured(fields_path)
    geometry = case["geometry"]
    spec = GEOMETRIES[geometry]
    case = copy.deepcopy(case)
    for key in spec.domain_required + spec.domain_optional:
        if key in measured and key != "theta_deg":
            case["domain"][key] = _measured(measured, key, meta_path, "the measured gap")
    if geometry in _NEEDS_PHI and "phi" not in case.get("material", {}):
        phi = _measured(measured, "phi", meta_path, f"{geometry} needs the packing fraction")
        case.setdefault("material", {})["phi"] = phi
    if spec.drive_keys:
        velocity_key = VELOCITY_DRIVE[geometry]
        if drive == "wall":
            value = _measured(measured, velocity_key, meta_path, "the measured wall drive")
            replacement = {velocity_key: value}
        elif drive == "stress":
            value = _measured(measured, "wall_shear_stress", meta_path,
                              "--drive stress: the measured wall shear stress")
            replacement = {"shear_stress": abs(value)}
        else:
            replacement = {velocity_key: near_wall_drive(geometry, measured, meta_path)}
        for key in spec.drive_keys:  # the measured drive replaces the case's
            case["loading"].pop(key, None)
        case["loading"].update(replacement)
    elif drive == "stress":
        raise CaseError(f"--drive stress: {geometry} is driven by gravity, not by a wall "
                        f"stress (drives here: wall, near_wall)")
    return validate_case(case, str(meta_path))


def dem_solver_case(case: dict, fields_path: str | Path, calibration: dict | None = None,
                    drive: str = "wall", source: str = "calibration") -> dict:
    """The case that ``continuum solve [--calibration] --dem-fields FIELDS`` runs: the case
    with the calibration's law and A (:func:`apply_calibration`, ``calibration`` None: the
    case's), then as the DEM run measured it (:func:`apply_dem_geometry`: gap, drive and, for
    the geometries with gravity unless the case gives one, ``geometry_measured.phi``). The
    inverse fit of A builds its cases through this function too
    (continuum.field_profiles.solver_case), so both stages solve the same problem."""
    if calibration is not None:
        case = apply_calibration(case, calibration, source)
    return apply_dem_geometry(case, fields_path, drive)


def near_wall_drive(geometry: str, measured: dict, meta_path: Path) -> float:
    """Wall drive of ``--drive near_wall``: the DEM flow's velocity difference across the gap."""
    low = _measured(measured, "v_near_low", meta_path, "--drive near_wall")
    high = _measured(measured, "v_near_high", meta_path, "--drive near_wall")
    if geometry == "annular_shear":  # angular velocities at the bins' radii; inner ring drives
        r_low = _measured(measured, "coordinate_near_low", meta_path, "--drive near_wall")
        r_high = _measured(measured, "coordinate_near_high", meta_path, "--drive near_wall")
        return low / r_low - high / r_high
    return high - low


def near_wall_shift(table, geometry: str, coordinate: str, measured: dict,
                    meta_path: Path) -> None:
    """Add the fixed wall's near-wall DEM velocity to a ``--drive near_wall`` profile's v, in
    place (``table``: a profile's ``columns``, or a DataFrame): plane/shear_gravity/inclined
    chute v += v_near_low; annular (rigid rotation at the outer bin's angular velocity) v += r
    v_near_high / r_near_high; vertical chute v += the mean of the two walls' near-wall velocities
    (the model's v is 0 at both walls)."""
    low = _measured(measured, "v_near_low", meta_path, "--drive near_wall")
    high = _measured(measured, "v_near_high", meta_path, "--drive near_wall")
    if geometry == "annular_shear":
        r_high = _measured(measured, "coordinate_near_high", meta_path, "--drive near_wall")
        table["v"] = table["v"] + table[coordinate] * high / r_high
    elif geometry == "vertical_chute":
        table["v"] = table["v"] + 0.5 * (low + high)
    else:
        table["v"] = table["v"] + low


def run_solve(args: argparse.Namespace) -> int:
    if args.drive != "wall" and not args.dem_fields:
        raise CaseError(f"--drive {args.drive}: needs --dem-fields (the measured drive)")
    case = load_case(args.case)
    calibration = _read_json(args.calibration, "calibration") if args.calibration else None
    if args.dem_fields:
        case = dem_solver_case(case, args.dem_fields, calibration, args.drive, args.calibration)
    elif calibration is not None:
        case = apply_calibration(case, calibration, args.calibration)
    from continuum.steady import solve  # (numpy; scipy.linalg at the first nonlocal solve)

    profile = solve(case, model=args.model, nodes=args.nodes, static_ok=args.static_ok)
    if args.calibration:
        profile.meta["model"]["calibration"] = str(args.calibration)
    if args.dem_fields:
        profile.meta["solver"]["dem_fields"] = str(args.dem_fields)
        profile.meta["solver"]["drive"] = args.drive
        if args.drive == "near_wall":
            measured, meta_path = read_geometry_measured(args.dem_fields)
            near_wall_shift(profile.columns, case["geometry"],
                            GEOMETRIES[case["geometry"]].coordinate, measured, meta_path)
            profile.meta["solver"]["near_wall_shift"] = (
                "v + the DEM's near-wall velocity of the fixed wall(s) (continuum.__main__."
                "near_wall_shift)")
    profile.write(args.out)
    solver = profile.solver
    print(f"{case['name']}: {args.model}, {solver['nodes']} nodes, {solver['control']} control, "
          f"wall mu = {solver['wall_mu']:.6g}"
          + (" (static: the model predicts no flow)" if solver.get("static") else "")
          + f" -> {args.out}")
    return 0


# --- calibrate, compare, summarize, hstop, evolve: their arguments -----------------------------

def add_calibrate_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("fields", nargs="+", type=input_file,
                        help="fields.csv of each run (fields.json beside)")
    parser.add_argument("-o", "--out", required=True,
                        help="calibration JSON (xi.csv of the direct extraction beside it)")
    parser.add_argument("--law", choices=tuple(LAWS), default=DEFAULT_LAW)
    parser.add_argument("--fix", action="append", default=[], metavar="KEY=VALUE",
                        help="fix a parameter (mu_s, b | mu_2, I_0; A: then A is not fitted); "
                        "repeatable")
    parser.add_argument("--wall-margin", type=float, default=BULK_WALL_MARGIN,
                        help="local law: bins closer than this to a wall are left out (d)")
    parser.add_argument("--method", choices=METHODS, default=DEFAULT_METHOD,
                        help="how A is measured (default both, A from the inverse fit)")
    parser.add_argument("--local-cases", nargs="+", metavar="NAME",
                        help="cases whose bulk feeds the local law (default: plane_shear ones)")
    parser.add_argument("--nonlocal-cases", nargs="+", metavar="NAME",
                        help="cases that feed A (default: all, if any is not plane_shear)")
    parser.add_argument("--inverse-free", nargs="+", default=[], metavar="PARAM",
                        help="law parameters also fitted by the inverse fit (e.g. mu_s b)")
    parser.add_argument("--fit-wall-fluidity", nargs="+", default=[], metavar="BOUNDARY",
                        help="fit a wall fluidity g_w (fluidity_bc {value: g_w}) at these "
                        "boundaries of each nonlocal case in the inverse fit")
    parser.add_argument("--xi-window", type=float, default=XI_WINDOW,
                        help="direct: half-width of the local fits (kernel widths)")
    parser.add_argument("--xi-wall-margin", type=float, default=XI_WALL_MARGIN,
                        help="nonlocal: bins closer to a wall are masked (kernel widths)")
    parser.add_argument("--xi-significance", type=float, default=XI_SIGNIFICANCE,
                        help="direct: standard errors by which lap g, g - g_loc and "
                        "mu - mu_s must differ from 0")
    parser.add_argument("--A-bounds", type=float, nargs=2, default=list(A_BOUNDS),
                        metavar=("LOW", "HIGH"), help="inverse: search interval of A")
    parser.add_argument("--rate-floor", type=float, default=RATE_FLOOR,
                        help="inverse: log-rate floor, in median shear-rate errors")
    parser.add_argument("--inverse-drive", choices=INVERSE_DRIVES, default=INVERSE_DRIVE,
                        help="inverse: what drives each solved case: fitted (each wall-driven "
                        "case's drive and fixed-wall slip fitted with A: wall slip not read as "
                        "nonlocality), or as solve --drive: the measured wall speed, wall shear "
                        "stress or near-wall DEM velocities")
    parser.add_argument("--no-xi-kernel-correction", action="store_true",
                        help="direct: report A and nu without the correction of the kernel's "
                        "bias (measured on the model's own noise-free tables)")
    parser.add_argument("--xi-noise-replicas", type=_at_least(0), default=XI_NOISE_REPLICAS,
                        metavar="N", help="direct: noisy copies of the model's tables that "
                        "measure the noise's bias and the extraction's spread (0: none)")
    parser.add_argument("--no-kinematic-g", action="store_true",
                        help="direct: do not extend g by the kinematic fluidity F(phi) dv/d "
                        "where the shear rate is not resolved")
    parser.add_argument("--bootstrap", type=_at_least(0), default=0, metavar="N",
                        help="bootstrap with N replicates of the tables (of their time "
                        "blocks where every table has them, else parametric): the spread of "
                        "mu_s, b, A, nu, g_w beside the reported errors")
    parser.add_argument("--bootstrap-seed", type=int, default=0, metavar="SEED")


def add_compare_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dem", required=True, type=input_file,
                        help="DEM fields.csv (fields.json beside)")
    parser.add_argument("--model", action="append", required=True, metavar="NAME=PROFILE.csv",
                        help="a continuum profile to compare; repeatable")
    parser.add_argument("--out", required=True, help="comparison JSON")


def add_summarize_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("comparisons", nargs="+", type=input_file,
                        help="comparison.json of each case")
    parser.add_argument("--out", required=True, help="summary JSON")


def add_hstop_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("case", type=input_file, help="case YAML file (geometry inclined_chute)")
    parser.add_argument("--theta-deg", type=float, nargs="+",
                        help="slope angle(s) in degrees instead of the case's domain.theta_deg")
    parser.add_argument("--nodes", type=NODES, default=HSTOP_NODES,
                        help="grid nodes of the eigenproblem")


def add_evolve_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("case", type=input_file, help="case YAML file")
    parser.add_argument("-o", "--out", required=True,
                        help="profile CSV (a JSON of the same stem beside)")
    parser.add_argument("--form", choices=FORMS, default=DEFAULT_FORM)
    parser.add_argument("--t-end", type=_above(allow_inf=True), default=math.inf,
                        help="final time (default: run until the steady state is reached)")
    parser.add_argument("--t0", type=_above(), default=RELAX_T0, help="the model's time scale t0")
    parser.add_argument("--dt", type=_above(), default=RELAX_DT,
                        help="first time step (units of t0)")
    parser.add_argument("--growth", type=_above(1.0, closed=True), default=RELAX_GROWTH,
                        help="step growth factor (>= 1)")
    parser.add_argument("--tol", type=_above(), default=RELAX_TOL,
                        help="steady residual tolerance")
    parser.add_argument("--max-steps", type=_at_least(1), default=RELAX_MAX_STEPS)
    parser.add_argument("--g0", choices=("gloc", "steady"), default="gloc",
                        help="initial fluidity: g_loc, or the steady nonlocal solution")
    parser.add_argument("--nodes", type=NODES, default=DEFAULT_NODES, help="grid nodes (>= 3)")


# --- entry point -------------------------------------------------------------------------------

class _OneLineParser(argparse.ArgumentParser):
    """argparse errors (unknown option, bad choice, ...) as one line on stderr, exit status 2."""

    def error(self, message: str):
        self.exit(2, f"error: {self.prog}: {message}\n")


# subcommand -> (its one-line help, the module of its run_<name>: None for this one)
SUBCOMMANDS = {
    "solve": ("steady continuum profile of a case", None),
    "calibrate": ("fit the local law mu(I) on plane-shear bulk and the nonlocal amplitude A on "
                  "tables of any geometry", "continuum.calibration"),
    "compare": ("error of continuum profiles against DEM", "continuum.compare"),
    "summarize": ("collect comparison JSONs into a summary", "continuum.compare"),
    "hstop": ("stopping height H_stop of an inclined_chute case", "continuum.cli_dynamic"),
    "evolve": ("dynamic fluidity of a case, profile at the end", "continuum.cli_dynamic"),
}


def build_parser() -> argparse.ArgumentParser:
    """The parser of every subcommand (light: imports no numpy, scipy or pandas)."""
    parser = _OneLineParser(prog="python -m continuum", description=__doc__.split("\n")[0])
    subparsers = parser.add_subparsers(dest="command", required=True)
    for name, (help_, _) in SUBCOMMANDS.items():
        globals()[f"add_{name}_arguments"](subparsers.add_parser(name, help=help_))
    return parser


def runner(command: str):
    """``run_<command>`` of the subcommand's module, imported now."""
    import importlib

    module = SUBCOMMANDS[command][1]
    where = sys.modules[__name__] if module is None else importlib.import_module(module)
    return getattr(where, f"run_{command}")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(sys.argv[1:] if argv is None else list(argv))
    try:
        return runner(args.command)(args)
    except (CaseError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
