"""Command line of the continuum stage: ``python -m continuum <subcommand> ...``.

One small pair of functions per subcommand: ``add_<name>_arguments(parser)`` and
``run_<name>(args) -> int``. ``solve`` is here; the subcommands of the other modules are registered
by each module's ``register_cli(subparsers)`` (it adds its subparser(s) and sets ``func`` with
``parser.set_defaults(func=...)``): ``calibrate`` (:mod:`continuum.calibration`), ``compare`` and
``summarize`` (:mod:`continuum.compare`), ``hstop`` and ``evolve`` (:mod:`continuum.cli_dynamic`),
listed in :data:`SUBCOMMANDS`. Only the module of the subcommand given is imported (``--help``
imports neither scipy nor pandas). Every error on bad input is one line on stderr and exit
status 2.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
from pathlib import Path

from granular_case.case import GEOMETRIES, CaseError, load_case, validate_case

_CALIBRATION_KEYS = ("mu_s", "b", "mu_2", "I_0", "A")


# --- solve -------------------------------------------------------------------------------------

def add_solve_arguments(parser: argparse.ArgumentParser) -> None:
    from continuum.steady import DEFAULT_NODES, MODELS

    parser.add_argument("case", help="case YAML file")
    parser.add_argument("-o", "--out", required=True,
                        help="profile CSV (a JSON of the same stem beside)")
    parser.add_argument("--model", choices=MODELS, default="nonlocal")
    parser.add_argument("--nodes", type=int, default=DEFAULT_NODES, help="grid nodes (>= 3)")
    parser.add_argument("--calibration", help="calibration JSON overriding mu_s, b | mu_2, I_0, A")
    parser.add_argument("--dem-fields", help="DEM field table whose JSON gives geometry_measured")
    parser.add_argument("--drive", choices=DRIVES, default="wall",
                        help="with --dem-fields: drive by the measured wall speed (wall), the "
                        "measured wall shear stress (stress) or the near-wall DEM velocities "
                        "(near_wall)")
    parser.set_defaults(func=run_solve)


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
    place: plane/shear_gravity/inclined chute v += v_near_low; annular (rigid rotation at the
    outer bin's angular velocity) v += r v_near_high / r_near_high; vertical chute v += the mean of
    the two walls' near-wall velocities (the model's v is 0 at both walls)."""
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
    from continuum.steady import solve

    case = load_case(args.case)
    if args.drive != "wall" and not args.dem_fields:
        raise CaseError(f"--drive {args.drive}: needs --dem-fields (the measured drive)")
    calibration = _read_json(args.calibration, "calibration") if args.calibration else None
    if args.dem_fields:
        case = dem_solver_case(case, args.dem_fields, calibration, args.drive, args.calibration)
    elif calibration is not None:
        case = apply_calibration(case, calibration, args.calibration)
    profile = solve(case, model=args.model, nodes=args.nodes)
    if args.calibration:
        profile.meta["model"]["calibration"] = str(args.calibration)
    if args.dem_fields:
        profile.meta["solver"]["dem_fields"] = str(args.dem_fields)
        profile.meta["solver"]["drive"] = args.drive
        if args.drive == "near_wall":
            measured, meta_path = read_geometry_measured(args.dem_fields)
            near_wall_shift(profile.table, case["geometry"],
                            GEOMETRIES[case["geometry"]].coordinate, measured, meta_path)
            profile.meta["solver"]["near_wall_shift"] = (
                "v + the DEM's near-wall velocity of the fixed wall(s) (continuum.__main__."
                "near_wall_shift)")
    profile.write(args.out)
    solver = profile.solver
    print(f"{case['name']}: {args.model}, {solver['nodes']} nodes, {solver['control']} control, "
          f"wall mu = {solver['wall_mu']:.6g} -> {args.out}")
    return 0


# --- entry point -------------------------------------------------------------------------------

class _OneLineParser(argparse.ArgumentParser):
    """argparse errors (unknown option, bad choice, ...) as one line on stderr, exit status 2."""

    def error(self, message: str):
        self.exit(2, f"error: {self.prog}: {message}\n")


# subcommand -> (module whose register_cli adds it, None: solve here; its one-line help)
SUBCOMMANDS = {
    "solve": (None, "steady continuum profile of a case"),
    "calibrate": ("continuum.calibration", "fit the local law mu(I) on plane-shear bulk and the "
                  "nonlocal amplitude A on tables of any geometry"),
    "compare": ("continuum.compare", "error of continuum profiles against DEM"),
    "summarize": ("continuum.compare", "collect comparison JSONs into a summary"),
    "hstop": ("continuum.cli_dynamic", "stopping height H_stop of an inclined_chute case"),
    "evolve": ("continuum.cli_dynamic", "dynamic fluidity of a case, profile at the end"),
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser with every subcommand registered (``command`` None), or with only the module of
    ``command`` imported and registered, the others listed by name and help (:data:`SUBCOMMANDS`;
    ``""``: none imported)."""
    import importlib

    parser = _OneLineParser(prog="python -m continuum", description=__doc__.split("\n")[0])
    subparsers = parser.add_subparsers(dest="command", required=True)
    wanted = SUBCOMMANDS.get(command, ("",))[0] if command is not None else None
    for name, (module, help_) in SUBCOMMANDS.items():
        if command is not None and module != wanted:
            subparsers.add_parser(name, help=help_)  # listed only
        elif module is None:
            add_solve_arguments(subparsers.add_parser(name, help=help_))
        elif name not in subparsers.choices:  # the module adds all of its subcommands
            importlib.import_module(module).register_cli(subparsers)
    return parser


def _command(argv: list[str]) -> str | None:
    """The subcommand named in ``argv`` (its first word that is not an option), if it is one."""
    first = next((a for a in argv if not a.startswith("-")), None)
    return first if first in SUBCOMMANDS else None


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    command = _command(argv)
    args = build_parser(command or "").parse_args(argv)
    try:
        return args.func(args)
    except (CaseError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
