# Config checking and the helpers the rules share. Everything here runs when the workflow is
# parsed, so a bad config stops before any job is scheduled, with the offending key named.

import math
import os
import re

from snakemake.exceptions import WorkflowError
from snakemake.utils import validate

from granular_case.case import GEOMETRIES, CaseError, deep_merge, validate_case

# 1. structure, types, enums, misspelt keys (the message names the key and its path)
validate(config, "../schemas/config.schema.yaml")


def merged_case(cfg, fragment, source):
    """One case: ``deep_merge(defaults, geometry_defaults[geometry], case)``, checked by
    continuum.case.validate_case. A key of ``defaults`` that the case's geometry does not have
    (e.g. a plane-shear ``domain.H`` or ``fluidity_bc.bottom`` under an annular case) is named,
    with where it belongs (``geometry_defaults``), instead of failing as unknown."""
    defaults = cfg.get("defaults", {})
    geometry = fragment.get("geometry", defaults.get("geometry"))
    per_geometry = cfg.get("geometry_defaults", {}).get(geometry, {})
    case = deep_merge(deep_merge(defaults, per_geometry), fragment)
    try:
        return validate_case(case, source)
    except CaseError as exc:
        unknown = re.search(r"unknown key '(\w+)\.(\w+)'", str(exc))
        if unknown and unknown.group(2) in defaults.get(unknown.group(1), {}):
            section, key = unknown.groups()
            if key not in fragment.get(section, {}) and key not in per_geometry.get(
                section, {}
            ):
                raise WorkflowError(
                    f"Invalid config: {source}: key 'defaults.{section}.{key}' does not apply "
                    f"to geometry {geometry!r} (its {section} keys: "
                    f"{exc.args[0].split('allowed here: ')[-1]}; put geometry-specific "
                    "defaults under geometry_defaults.<geometry>"
                ) from None
        raise WorkflowError(f"Invalid config: {exc}") from None


def merged_cases(cfg):
    """Each case merged over the defaults (merged_case). Returns ``{name: case}`` in config
    order. Raises WorkflowError naming the case and the key."""
    cases = {}
    for i, fragment in enumerate(cfg["cases"]):
        source = f"config cases[{i}]"
        case = merged_case(cfg, fragment, source)
        name = case["name"]
        if name in cases:
            first = list(cases).index(name)
            raise WorkflowError(
                f"Invalid config: {source}: key 'name' = {name!r} is not unique "
                f"(also cases[{first}]); case names must differ"
            )
        cases[name] = case
    return cases


# 2. semantics, per geometry, of every merged case
CASES = merged_cases(config)
R = os.path.normpath(config.get("results", "results"))
CALIBRATION = config["calibration"]
if "cases" in CALIBRATION:  # named cases, else every case of the calibration geometries
    for name in CALIBRATION["cases"]:
        if name not in CASES or CASES[name]["geometry"] != "plane_shear":
            raise WorkflowError(
                f"Invalid config: key 'calibration.cases' names {name!r}: not a plane_shear "
                f"case of this campaign (its plane_shear cases: "
                f"{', '.join(n for n, c in CASES.items() if c['geometry'] == 'plane_shear')})"
            )
    CALIBRATION_CASES = list(CALIBRATION["cases"])
else:
    CALIBRATION_CASES = [
        name
        for name, case in CASES.items()
        if case["geometry"] in CALIBRATION.get("geometries", ["plane_shear"])
    ]
if not CALIBRATION_CASES:
    raise WorkflowError(
        "Invalid config: key 'calibration.geometries' = "
        f"{CALIBRATION.get('geometries')!r} selects none of the cases; "
        "the calibration needs at least one"
    )
for name in CALIBRATION.get("nonlocal_cases", []):
    if name not in CASES:
        raise WorkflowError(
            f"Invalid config: key 'calibration.nonlocal_cases' names {name!r}: not a case of "
            f"this campaign (its cases: {', '.join(CASES)})"
        )
BOUNDARIES = sorted(
    {b for c in CASES.values() for b in GEOMETRIES[c["geometry"]].boundaries}
)
for boundary in CALIBRATION.get("fit_wall_fluidity", []):
    if boundary not in BOUNDARIES:
        raise WorkflowError(
            f"Invalid config: key 'calibration.fit_wall_fluidity' names {boundary!r}: no case "
            f"of this campaign has a boundary of that name (boundaries: {', '.join(BOUNDARIES)})"
        )


wildcard_constraints:
    case="|".join(re.escape(name) for name in CASES),
    model="local|nonlocal",
    drive="stress|near_wall",


# helper scripts called from shell commands (script: directives find theirs on their own)
SCRIPTS = os.path.join(workflow.basedir, "workflow", "scripts")


def case_dir(name):
    return f"{R}/cases/{name}"


def dem_np(wildcards):
    """MPI ranks of one DEM run: the case's run.np, else its dem.np, else the config's dem.np."""
    case = CASES[wildcards.case]
    return case.get("run", {}).get(
        "np", case.get("dem", {}).get("np", config["dem"]["np"])
    )


def coarse_graining(wildcards):
    """Coarse-graining settings of one case: config, then the case's own section, then the
    case's run.transient_strain (the strain discarded at the start of the measured phase).
    """
    case = CASES[wildcards.case]
    settings = deep_merge(config["coarse_graining"], case.get("coarse_graining", {}))
    if "transient_strain" in case.get("run", {}):
        settings["skip_strain"] = case["run"]["transient_strain"]
    return settings


def skip_option(wildcards):
    """`--skip T` for a skip_time (the chutes: no wall-driven strain), else `--skip-strain S`,
    or nothing for skip_strain 'auto' (absent): coarse-graining then starts at the steady
    window the DEM stage detected (docs/dem.md, "Steady state")."""
    settings = coarse_graining(wildcards)
    if "skip_time" in settings:
        return f" --skip {settings['skip_time']}"
    skip = settings.get("skip_strain", "auto")
    return "" if skip == "auto" else f" --skip-strain {skip}"


def calibration_args():
    """Command-line options of `python -m continuum calibrate` from the config: the local law
    from the calibration cases' bulk (--local-cases), A from every case's fields (or
    calibration.nonlocal_cases) by calibration.method."""
    args = [f"--law {CALIBRATION['law']}"]
    if "wall_margin" in CALIBRATION:
        args.append(f"--wall-margin {CALIBRATION['wall_margin']}")
    args.append("--local-cases " + " ".join(CALIBRATION_CASES))
    if "nonlocal_cases" in CALIBRATION:
        args.append("--nonlocal-cases " + " ".join(CALIBRATION["nonlocal_cases"]))
    args.append(f"--method {CALIBRATION.get('method', 'both')}")
    for key, option in (
        ("inverse_free", "--inverse-free"),
        ("fit_wall_fluidity", "--fit-wall-fluidity"),
        ("A_bounds", "--A-bounds"),
    ):
        if CALIBRATION.get(key):
            args.append(f"{option} " + " ".join(str(v) for v in CALIBRATION[key]))
    for key, option in (
        ("xi_wall_margin", "--xi-wall-margin"),
        ("rate_floor", "--rate-floor"),
        ("inverse_drive", "--inverse-drive"),
        ("bootstrap", "--bootstrap"),
        ("xi_noise_replicas", "--xi-noise-replicas"),
    ):
        if key in CALIBRATION:
            args.append(f"{option} {CALIBRATION[key]}")
    if not CALIBRATION.get("kinematic_g", True):
        args.append("--no-kinematic-g")
    if not CALIBRATION.get("xi_kernel_correction", True):
        args.append("--no-xi-kernel-correction")
    args += [
        f"--fix {key}={value}" for key, value in CALIBRATION.get("fix", {}).items()
    ]
    return " ".join(args)


# the drives of the scored profiles (continuum solve --drive); `wall` is the case's own drive
DRIVES = config.get("comparison", {}).get("drives", ["wall", "stress", "near_wall"])


def case_drives(name):
    """The drives scored for one case: a gravity-driven flow has no wall stress to impose."""
    gravity_driven = GEOMETRIES[CASES[name]["geometry"]].gravity_driven
    return [d for d in DRIVES if not (gravity_driven and d == "stress")]


def profile_name(model, drive):
    """local, nonlocal (drive wall), local_stress, nonlocal_near_wall, ..."""
    return model if drive == "wall" else f"{model}_{drive}"


def comparison_inputs(wildcards):
    inputs = {"dem": f"{case_dir(wildcards.case)}/fields.csv"}
    for drive in case_drives(wildcards.case):
        for model in ("local", "nonlocal"):
            name = profile_name(model, drive)
            inputs[name] = f"{case_dir(wildcards.case)}/continuum_{name}.csv"
    return inputs


def comparison_models(wildcards):
    """`--model NAME=PROFILE.csv` of every profile of the case (comparison_inputs)."""
    return " ".join(
        f"--model {name}={path}"
        for name, path in comparison_inputs(wildcards).items()
        if name != "dem"
    )


def dem_grains(name):
    """Rough grain count of a case (its area or volume over a grain's): sizes the DEM job."""
    case = CASES[name]
    domain, dim = case["domain"], case.get("dimension", 2)
    if case["geometry"] == "annular_shear":
        area = math.pi * (domain["r_outer"] ** 2 - domain["r_inner"] ** 2)
        size = area * (domain.get("L", 1.0) if dim == 3 else 1.0)
    else:
        gap = domain.get("H", domain.get("W", 10.0))
        length = domain.get("L", 2.0 * gap)
        size = gap * length * (domain.get("W", length) if dim == 3 else 1.0)
    return max(1, int(size / (math.pi / 4 if dim == 2 else math.pi / 6)))


def dem_runtime(wildcards):
    """Minutes asked of the scheduler for one DEM run: ~2 minutes per 1000 grains and unit of
    strain (or 10 time units) per rank on one core, times 3 for safety, at least 10."""
    case = CASES[wildcards.case]
    run = case.get("run", {})
    length = run.get("strain", run.get("time", 10.0) / 10.0)
    work = dem_grains(wildcards.case) / 1000 * length * 2.0 / max(1, dem_np(wildcards))
    return max(10, int(3 * work))


def dem_mem_mb(wildcards):
    """Memory of one DEM job: 1 GB per rank plus 1 MB per 10 grains."""
    return 1000 * dem_np(wildcards) + dem_grains(wildcards.case) // 10


PLANE_SHEAR_CASES = [
    name for name, case in CASES.items() if case["geometry"] == "plane_shear"
]


def report_outputs():
    """Every figure and table of the report (rules in figures.smk)."""
    return [
        f"{R}/figures/summary.html",
        f"{R}/figures/runs.html",
        f"{R}/figures/mu_I.png",
        f"{R}/figures/xi_collapse.png",
        f"{R}/figures/wall_layers.png",
        f"{R}/figures/wall_layer_scaling.png",
        *expand(f"{R}/figures/profiles_{{case}}.png", case=CASES),
        *expand(f"{R}/figures/snapshot_{{case}}.png", case=CASES),
    ]


def final_outputs():
    """The summary and every figure and table of the report (report_outputs)."""
    return [f"{R}/summary.json", f"{R}/summary.tsv", *report_outputs()]
