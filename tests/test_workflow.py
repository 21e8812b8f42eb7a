"""The Snakemake workflow: lint and format, config checking, the DAG, and runs of the pipeline.

* ``ruff check .``, ``snakefmt --check .`` and ``snakemake --lint`` pass (so one ``pytest`` covers
  the repository's style checks);
* an invalid config (unknown geometry, negative pressure, missing key, misspelt key, duplicate
  case name) stops the dry run before any job, with the offending key named;
* the dry runs of config/config.yaml and config/ci.yaml list the expected jobs per rule;
* editing a case reruns it (params trigger) and the written case.yaml is the merged case;
* downstream of DEM: synthetic homogeneous field tables through calibration, both continuum
  models, comparison, summary, figures and the report (real continuum CLI);
* end to end (slow): the CI campaign, DEM included, into a temporary directory.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
CI = ROOT / "config" / "ci.yaml"
WALL_LAYERS = ROOT / "config" / "wall_layers.yaml"
DEFAULT = ROOT / "config" / "config.yaml"

# rule -> jobs per case (None: one job per campaign); solve_driven: 2 models x (stress, near_wall)
# for the wall-driven geometries, 2 x near_wall for the gravity-driven ones
PER_CASE = {"case_yaml": 1, "dem": 1, "coarsegrain": 1, "solve": 2, "compare": 1,
            "plot_profiles": 1, "plot_snapshot": 1}
ONCE = ("calibrate", "plot_mu_I", "plot_xi", "plot_wall_layers", "summarize", "summary_table",
        "report_summary", "report_runs", "all")
GRAVITY_DRIVEN = ("vertical_chute", "inclined_chute")


def merged(config: dict, fragment: dict) -> dict:
    """A campaign's case as the workflow merges it (defaults, geometry_defaults, case)."""
    from continuum.case import deep_merge, validate_case

    defaults = config.get("defaults", {})
    geometry = fragment.get("geometry", defaults.get("geometry"))
    per_geometry = config.get("geometry_defaults", {}).get(geometry, {})
    return validate_case(deep_merge(deep_merge(defaults, per_geometry), fragment))


def tool(name: str) -> str:
    """A console script of the running interpreter's environment (else from PATH)."""
    path = BIN / name
    return str(path) if path.exists() else name


def run(args, cwd=ROOT, timeout=600) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"  # rules call `python -m ...`
    return subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)


def snakemake(*args, cwd=ROOT, timeout=600) -> subprocess.CompletedProcess:
    return run([tool("snakemake"), "--snakefile", str(ROOT / "Snakefile"), *args], cwd=cwd,
               timeout=timeout)


def output(proc: subprocess.CompletedProcess) -> str:
    return proc.stdout + proc.stderr


def job_counts(text: str) -> dict[str, int]:
    """The 'Job stats' table of a (dry) run: {rule: count}."""
    match = re.search(r"Job stats:\njob\s+count\n[- ]+\n(.*?)\ntotal\s+(\d+)", text, re.S)
    assert match, f"no job stats in:\n{text[-3000:]}"
    counts = {}
    for line in match.group(1).splitlines():
        rule, count = line.split()
        counts[rule] = int(count)
    assert sum(counts.values()) == int(match.group(2))
    return counts


def expected_counts(config_path: Path) -> dict[str, int]:
    config = yaml.safe_load(config_path.read_text())
    cases = [merged(config, fragment) for fragment in config["cases"]]
    n = len(cases)
    counts = {rule: per * n for rule, per in PER_CASE.items()}
    counts["solve_driven"] = sum(2 if c["geometry"] in GRAVITY_DRIVEN else 4 for c in cases)
    counts.update({rule: 1 for rule in ONCE})
    return counts


def write_config(tmp_path: Path, edit, name: str = "bad.yaml") -> Path:
    config = yaml.safe_load(CI.read_text())
    edit(config)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    return path


# --- style ---------------------------------------------------------------------------------------

def test_ruff_clean():
    proc = run([tool("ruff"), "check", "."])
    assert proc.returncode == 0, output(proc)


def test_snakefmt_clean():
    proc = run([tool("snakefmt"), "--check", "."])
    assert proc.returncode == 0, output(proc)


def test_snakemake_lint_clean():
    proc = snakemake("--lint")
    assert proc.returncode == 0, output(proc)
    assert "Congratulations, your workflow is in a good condition" in output(proc)


# --- config checking ----------------------------------------------------------------------------

def _set(path: str, value):
    """An edit that sets config[path] (dotted; integers index lists)."""
    def edit(config):
        *parents, last = path.split(".")
        node = config
        for key in parents:
            node = node[int(key)] if key.isdigit() else node[key]
        node[int(last) if last.isdigit() else last] = value
    return edit


def _delete(path: str):
    def edit(config):
        *parents, last = path.split(".")
        node = config
        for key in parents:
            node = node[int(key)] if key.isdigit() else node[key]
        del node[int(last) if last.isdigit() else last]
    return edit


BAD_CONFIGS = {
    # what is wrong: (edit of config/ci.yaml, text the error must contain)
    "unknown geometry": (_set("cases.1.geometry", "plane_sheer"), "'geometry'"),
    "negative pressure": (_set("geometry_defaults.plane_shear.loading.pressure", -1.0),
                          "['pressure']"),
    "missing domain key": (_delete("geometry_defaults.plane_shear.domain.H"),
                           "missing key 'domain.H'"),
    "default of one geometry for all": (_set("defaults.domain", {"H": 12}),
                                        "key 'defaults.domain.H' does not apply to geometry "
                                        "'annular_shear'"),
    "boundary of another geometry": (_set("geometry_defaults.annular_shear.fluidity_bc",
                                          {"bottom": "neumann"}), "'bottom' is not one of"),
    "calibration case of another geometry": (_set("calibration.cases", ["ci_annular"]),
                                             "key 'calibration.cases' names 'ci_annular'"),
    "missing case name": (_delete("cases.0.name"), "'name' is a required property"),
    "missing wall drive": (_delete("cases.2.loading"), "wall_velocity, shear_stress"),
    "unknown calibration method": (_set("calibration.method", "magic"), "'magic' is not one of"),
    "nonlocal case not in the campaign": (_set("calibration.nonlocal_cases", ["nope"]),
                                          "key 'calibration.nonlocal_cases' names 'nope'"),
    "wall fluidity of no boundary": (_set("calibration.fit_wall_fluidity", ["roof"]),
                                     "key 'calibration.fit_wall_fluidity' names 'roof'"),
    "misspelt grain key": (_set("defaults.grains.fricton", 0.4), "'fricton' was unexpected"),
    "misspelt section": (_set("coarse_grainig", {"kernel": "gaussian"}), "'coarse_grainig'"),
    "misspelt stage key": (_set("calibration.wall_margn", 3), "'wall_margn'"),
    "bad enum": (_set("coarse_graining.kernel", "gauss"), "'gauss' is not one of"),
    "key for another geometry": (_set("cases.0.domain", {"r_inner": 5.0}),
                                 "unknown key 'domain.r_inner'"),
    "duplicate case name": (_set("cases.2.name", "ci_V0.4"),
                            "key 'name' = 'ci_V0.4' is not unique"),
    "yaml 1.1 float": (_set("defaults.grains.stiffness", "1.0e4"), "['stiffness']"),
}


@pytest.mark.parametrize("what", list(BAD_CONFIGS))
def test_invalid_config_stops_before_any_job(tmp_path, what):
    edit, message = BAD_CONFIGS[what]
    config = write_config(tmp_path, edit)
    proc = snakemake("-n", "--configfile", str(config), "--directory", str(tmp_path))
    text = output(proc)
    assert proc.returncode != 0, text
    assert message in text, text
    assert "Job stats" not in text and "rule dem:" not in text, text
    assert not (tmp_path / "results").exists()


def test_valid_configs_pass_case_validation():
    for path in (DEFAULT, CI, WALL_LAYERS):
        config = yaml.safe_load(path.read_text())
        names = [merged(config, c)["name"] for c in config["cases"]]
        assert len(set(names)) == len(names) >= 3


def test_campaigns_state_their_wall_clock():
    for path in sorted((ROOT / "config").glob("*.yaml")):
        head = path.read_text()[:1500]
        pattern = r"[Ee]xpected wall clock on a 2-core machine[^:]*: ~\d+ minutes"
        assert re.search(pattern, head), path


def test_ci_campaign_covers_every_geometry_3d_and_liggghts():
    from continuum.case import GEOMETRIES

    config = yaml.safe_load(CI.read_text())
    cases = [merged(config, c) for c in config["cases"]]
    assert {c["geometry"] for c in cases if c["dimension"] == 2} == set(GEOMETRIES)
    assert any(c["dimension"] == 3 for c in cases)
    assert any(c["engine"] == "liggghts" for c in cases)


def test_campaigns_span_the_inertial_numbers():
    """Wall velocities chosen for I = (V/H) d sqrt(rho_s/P) over a decade within the dense
    regime (a mu(I) fit needs a lever arm; above I ~ 0.2 the 2D flow turns intermittent)."""
    for path in (DEFAULT, CI):
        config = yaml.safe_load(path.read_text())
        values = []
        calibrated = config["calibration"].get("cases")
        for fragment in config["cases"]:
            case = merged(config, fragment)
            if case["geometry"] != "plane_shear" or (calibrated
                                                     and case["name"] not in calibrated):
                continue
            material, loading = case["material"], case["loading"]
            values.append(loading["wall_velocity"] / case["domain"]["H"] * material["d"]
                          * math.sqrt(material["rho_s"] / loading["pressure"]))
        assert 0.005 <= min(values) <= 0.04 and 0.08 <= max(values) <= 0.25, (path, values)
        assert max(values) / min(values) >= 5, (path, values)


# --- the DAG ------------------------------------------------------------------------------------

@pytest.mark.parametrize("config", [DEFAULT, CI, WALL_LAYERS],
                         ids=["default", "ci", "wall_layers"])
def test_dry_run_lists_expected_jobs(tmp_path, config):
    proc = snakemake("-n", "--configfile", str(config), "--directory", str(tmp_path))
    assert proc.returncode == 0, output(proc)
    assert job_counts(output(proc)) == expected_counts(config)


def test_default_config_used_without_configfile(tmp_path):
    # results elsewhere, so that a campaign already run in the checkout does not shrink the DAG
    proc = snakemake("-n", "--config", f"results={tmp_path / 'results'}")
    assert proc.returncode == 0, output(proc)
    assert job_counts(output(proc)) == expected_counts(DEFAULT)


def test_dry_run_commands_follow_config(tmp_path):
    proc = snakemake("-n", "-p", "--configfile", str(CI), "--directory", str(tmp_path),
                     "--config", "results=out/campaign")
    text = output(proc)
    assert proc.returncode == 0, text
    assert "python -m dem_inputs run out/campaign/cases/ci_V0.4/case.yaml " \
           "--out out/campaign/cases/ci_V0.4/dem --np 1" in text
    # skip_strain: auto -> no --skip-strain: coarse-graining starts at the detected steady window;
    # a case's run.transient_strain -> --skip-strain, its coarse_graining.skip_time -> --skip
    coarsegrain = {m.group(1): m.group(0) for m in re.finditer(
        r"python -m coarsegrain profile out/campaign/cases/(\S+)/dem/dumps .*", text)}
    assert "--kernel gaussian --width 1.0 --bins 48 > out/campaign/logs/coarsegrain/ci_V0.4.log" \
        in coarsegrain["ci_V0.4"]
    assert "--skip" not in coarsegrain["ci_V0.4"]
    assert "--bins 48 --skip-strain 2.0 >" in coarsegrain["ci_annular"]
    assert "--bins 48 --skip 60 >" in coarsegrain["ci_vertical_chute"]
    # every case's fields feed the calibration: the local law from calibration.cases, A from all
    names = [c["name"] for c in yaml.safe_load(CI.read_text())["cases"]]
    assert re.search(r"python -m continuum calibrate "
                     + "".join(rf"out/campaign/cases/{re.escape(n)}/fields.csv " for n in names)
                     + r"--out out/campaign/calibration.json --law linear --wall-margin 3 "
                     r"--local-cases ci_V0.4 ci_V1.0 ci_V2.4 --method both ", text), text
    assert "--fix A=" not in text  # A is measured, not pinned
    for model in ("local", "nonlocal"):
        assert (f"python -m continuum solve out/campaign/cases/ci_V2.4/case.yaml --out "
                f"out/campaign/cases/ci_V2.4/continuum_{model}.csv --model {model} "
                "--calibration out/campaign/calibration.json "
                "--dem-fields out/campaign/cases/ci_V2.4/fields.csv") in text
    assert "out/campaign/logs/dem/ci_V1.0.log" in text
    assert "out/campaign/benchmarks/dem/ci_V1.0.tsv" in text
    assert " results/" not in text


def test_case_overrides_reach_commands(tmp_path):
    def edit(config):
        config["cases"][0]["run"] = {"np": 2, "transient_strain": 0.25}
        config["cases"][0]["coarse_graining"] = {"bins": 24}

    config = write_config(tmp_path, edit, "override.yaml")
    proc = snakemake("-n", "-p", "--configfile", str(config), "--directory", str(tmp_path),
                     "--cores", "2")
    text = output(proc)
    assert proc.returncode == 0, text
    assert "--out results/cases/ci_V0.4/dem --np 2" in text
    assert "ci_V0.4/fields.csv --kernel gaussian --width 1.0 --bins 24 --skip-strain 0.25" in text
    assert "ci_V1.0/fields.csv --kernel gaussian --width 1.0 --bins 48 > " in text


def test_case_yaml_is_merged_case_and_edits_rerun_it(tmp_path):
    target = "results/cases/ci_V1.0/case.yaml"
    proc = snakemake("--configfile", str(CI), "--directory", str(tmp_path), "--cores", "1",
                     target)
    assert proc.returncode == 0, output(proc)
    config = yaml.safe_load(CI.read_text())
    written = yaml.safe_load((tmp_path / target).read_text())
    assert written == merged(config, config["cases"][1])
    assert (tmp_path / "results/logs/case_yaml/ci_V1.0.log").exists()
    assert (tmp_path / "results/benchmarks/case_yaml/ci_V1.0.tsv").exists()

    proc = snakemake("-n", "--configfile", str(CI), "--directory", str(tmp_path), target)
    assert "Nothing to be done" in output(proc), output(proc)
    edited = write_config(tmp_path, _set("cases.1.loading.wall_velocity", 1.1), "edited.yaml")
    proc = snakemake("-n", "--configfile", str(edited), "--directory", str(tmp_path))
    text = output(proc)
    assert proc.returncode == 0, text
    counts = job_counts(text)
    n = len(config["cases"])
    assert counts["case_yaml"] == n and counts["dem"] == n  # n - 1 never built + 1 edited
    assert re.search(r"rule case_yaml:\n(?:.*\n)*?.*ci_V1\.0/case\.yaml(?:.*\n)*?\s+reason:.*"
                     r"[Pp]arams", text), text


# --- runs ---------------------------------------------------------------------------------------

def synthetic_fields(case: dict, bins: int, mu_s: float, b: float, seed: int) -> pd.DataFrame:
    """A homogeneous plane-shear field table of a run that follows mu = mu_s + b I exactly in
    the mean (noise of known size on top), as coarsegrain would write it."""
    rng = np.random.default_rng(seed)
    height, speed = case["domain"]["H"], case["loading"]["wall_velocity"]
    pressure = case["loading"]["pressure"]
    d, rho_s = case["material"]["d"], case["material"]["rho_s"]
    y = (np.arange(bins) + 0.5) * height / bins
    rate = speed / height
    inertial = rate * d * math.sqrt(rho_s / pressure)
    mu = mu_s + b * inertial + rng.normal(0.0, 0.004, bins)
    gamma_dot = rate + rng.normal(0.0, 0.002, bins)
    return pd.DataFrame({
        "y": y, "phi": 0.8, "v": speed * y / height + rng.normal(0.0, 0.005, bins),
        "v_err": 0.005, "p": pressure, "p_err": 0.01, "tau": mu * pressure, "tau_err": 0.004,
        "mu": mu, "mu_err": 0.004, "gamma_dot": gamma_dot,
        "gamma_dot_err": 0.002, "I": inertial, "I_err": 0.002 * d * math.sqrt(rho_s / pressure),
        "g": gamma_dot / mu, "g_err": np.hypot(0.002 / mu, gamma_dot * 0.004 / mu**2),
    })


def synthetic_annular_fields(case: dict, mu_s: float, b: float, A: float,
                             seed: int) -> tuple[pd.DataFrame, dict]:
    """An annular field table made by the steady NGF solver with the law (mu_s, b) and A,
    smoothed by the campaign's kernel (w = 1) and given kernel-correlated noise
    (continuum.calibration_synthetic), with the geometry_measured that coarsegrain writes."""
    from continuum.calibration_synthetic import Noise
    from continuum.calibration_synthetic import synthetic_fields as solver_fields

    material = {**case["material"], "mu_s": mu_s, "b": b, "A": A, "phi": 0.8}
    table, meta = solver_fields({**case, "material": material}, 1.0,
                                np.random.default_rng(seed), Noise().scaled(0.5))
    r, v = table["r"].to_numpy(), table["v"].to_numpy()
    domain = case["domain"]
    meta["case"] = case
    meta["geometry_measured"] = {
        "H": domain["r_outer"] - domain["r_inner"], "r_inner": domain["r_inner"],
        "r_outer": domain["r_outer"], "wall_omega": case["loading"]["wall_omega"],
        "wall_shear_stress": float(table["tau"].iloc[0]), "v_near_low": float(v[2]),
        "coordinate_near_low": float(r[2]), "v_near_high": float(v[-3]),
        "coordinate_near_high": float(r[-3]), "slip_fraction": 0.0}
    return table, meta


def test_downstream_of_dem_with_synthetic_fields(tmp_path):
    """Calibration, both models under every drive, comparison, summary, figures and report on
    synthetic DEM tables of the CI campaign's plane-shear cases and its annular case (the DEM
    and coarse-graining jobs are up to date, so they do not run): the local law comes from the
    plane-shear bulk, A is measured on the fields (the annulus, made by the solver with
    A = 0.45, not the campaign's default 0.7) and feeds the nonlocal solves."""
    from continuum.case import write_case

    a_true = 0.45

    def plane_and_annular(config):
        fitted = config["calibration"]["cases"]
        config["cases"] = [c for c in config["cases"]
                           if c["name"] in fitted or c["geometry"] == "annular_shear"]

    campaign = write_config(tmp_path, plane_and_annular, "plane.yaml")
    config = yaml.safe_load(campaign.read_text())
    assert "fix" not in config["calibration"]
    plane = config["calibration"]["cases"]
    results = tmp_path / "results"
    for i, fragment in enumerate(config["cases"]):
        case = merged(config, fragment)
        cdir = results / "cases" / case["name"]
        (cdir / "dem").mkdir(parents=True)
        write_case(case, cdir / "case.yaml")
        (cdir / "dem" / "manifest.json").write_text(json.dumps({"status": "complete"}))
        if case["geometry"] == "annular_shear":
            table, meta = synthetic_annular_fields(case, 0.28, 0.9, a_true, i)
            table.to_csv(cdir / "fields.csv", index=False)
            (cdir / "fields.json").write_text(json.dumps(meta, default=float))
            continue
        table = synthetic_fields(case, 48, 0.28, 0.9, i)
        table.to_csv(cdir / "fields.csv", index=False)
        speed = case["loading"]["wall_velocity"]
        meta = {"case": case, "coarse_graining": {"kernel": "gaussian", "width": 1.0, "bins": 48},
                "window": {"start": 0.5, "end": 2.0, "frames": 8}, "units": "reduced (d, rho_s, P)",
                "geometry_measured": {"H": case["domain"]["H"], "wall_velocity": speed,
                                      "wall_shear_stress": float(table["tau"].mean()),
                                      "v_near_low": 0.05 * speed, "v_near_high": 0.95 * speed,
                                      "slip_low": 0.05 * speed, "slip_high": -0.05 * speed,
                                      "slip_fraction": 0.1}}
        (cdir / "fields.json").write_text(json.dumps(meta))
    args = ("--configfile", str(campaign), "--directory", str(tmp_path), "--cores", "2")
    proc = snakemake(*args, "--rerun-triggers", "mtime")
    text = output(proc)
    assert proc.returncode == 0, text
    counts = job_counts(text)
    assert "dem" not in counts and "coarsegrain" not in counts, counts
    assert counts["solve"] == 8 and counts["solve_driven"] == 16, counts

    calibration = json.loads((results / "calibration.json").read_text())
    assert abs(calibration["mu_s"] - 0.28) < 5 * calibration["mu_s_err"] + 0.01
    assert sorted(calibration["cases"]) == sorted(c["name"] for c in config["cases"])
    assert calibration["local_cases"] == plane
    # A measured (inverse fit on the annulus; the plane-shear tables carry no information on A)
    assert calibration["A_method"] == "inverse" and "A" not in calibration["fixed"]
    assert 0 < calibration["A_err"] < 0.1 and math.isfinite(calibration["A_err"])
    assert abs(calibration["A"] - a_true) < 3 * calibration["A_err"], calibration["A"]
    # ... and it feeds the nonlocal solves (continuum solve --calibration)
    annular = next(c["name"] for c in config["cases"] if c["name"] not in plane)
    solved = json.loads((results / "cases" / annular / "continuum_nonlocal.json").read_text())
    assert solved["model"]["A"] == calibration["A"], solved["model"]
    summary = json.loads((results / "summary.json").read_text())
    assert summary["models"] == sorted(f"{m}{d}" for m in ("local", "nonlocal")
                                       for d in ("", "_stress", "_near_wall"))
    for fragment in config["cases"]:
        if fragment["name"] not in plane:
            continue
        entry = summary["cases"][fragment["name"]]
        assert entry["dem"]["slip_fraction"] == 0.1
        for model in summary["models"]:
            error = entry[model]["v_rel_l2"]
            assert error is not None and math.isfinite(error) and error < 0.5, (model, error)
        # the homogeneous flow at the bulk stress: the stress-driven local law recovers the rate
        # within the noise (log10 of the ratio: a few hundredths of a decade)
        assert entry["local_stress"]["log_gamma_dot_rms"] < 0.1, entry["local_stress"]
    table = pd.read_csv(results / "summary.tsv", sep="\t")
    assert sorted(table["case"]) == sorted(c["name"] for c in config["cases"])
    assert "local.v_rel_l2" in table and "nonlocal.v_rel_l2" in table
    for figure in ["mu_I", *(f"profiles_{c['name']}" for c in config["cases"])]:
        assert (results / "figures" / f"{figure}.png").stat().st_size > 10_000
    for rule in ("calibrate", "summarize", "plot_mu_I"):
        assert (results / "benchmarks" / f"{rule}.tsv").exists()

    report = results / "report.html"
    proc = snakemake(*args, "--report", str(report))
    assert proc.returncode == 0, output(proc)
    assert report.stat().st_size > 100_000


def field_balance(case_dir: Path) -> dict:
    """Momentum (torque) balance of one case's coarse-grained fields over the middle half of the
    span, against what the DEM measured on its walls (fields.json geometry_measured).

    * ``scatter``: relative scatter over the bulk of what the balance keeps uniform: plane shear
      |sxy| and syy, shear_gravity |sxy| (x has no gravity), annulus r^2 s_rt (torque T =
      2 pi r^2 s_rt on every circle; s_rt the symmetric shear component), vertical chute sxx;
    * ``wall``: {name: (bulk mean of the field, the wall's value, error)}: plane shear and
      shear_gravity |sxy| = the top wall's shear stress, plane shear syy = its normal stress,
      annulus 2 pi r^2 s_rt = the inner ring's torque, vertical chute sxx = the walls' normal
      stress; shear_gravity syy - g M_above = the top wall's normal stress, inclined chute
      szz + g cos(theta) M_below = the base's. The error is the bulk mean of the bins' standard
      errors (they share the window's temporal fluctuations: the bulk mean's is not much less).
    * ``weight_slope``: gravity-loaded flows, the slope of a stress against the weight of the
      grains between the point and a reference, M(q) = int rho dq, over g: 1 in steady balance
      (shear_gravity syy and inclined szz against the weight above, g cos theta for the incline;
      vertical chute: -d sxy/dM across the chute, the walls carry the weight by shear; fitted
      over every bin 2.5 kernel widths or more from the walls).

    The stress of the grains between the walls' centre lines is coarse-grained by a kernel that
    reaches past them (the walls' own grains carry no field), so next to a wall a uniform stress
    s reads s (C(q - q_low) - C(q - q_high)), C the kernel's CDF (docs/coarsegrain.md "Near
    walls"). The narrow annulus' bulk lies within 1.2 d (1.2 kernel widths) of its walls: its
    r^2 s_rt is divided by that dilution (Gaussian kernel; negligible in the wider cases)."""
    table = pd.read_csv(case_dir / "fields.csv")
    meta = json.loads((case_dir / "fields.json").read_text())
    case, measured, cg = meta["case"], meta["geometry_measured"], meta["coarse_graining"]
    geo = case["geometry"]
    coord = {"annular_shear": "r", "vertical_chute": "x", "inclined_chute": "z"}.get(geo, "y")
    q = table[coord].to_numpy()
    bulk = (q > q[0] + 0.25 * (q[-1] - q[0])) & (q < q[-1] - 0.25 * (q[-1] - q[0]))
    scatter, wall = {}, {}

    def spread(values):
        return float(np.std(values[bulk]) / abs(np.mean(values[bulk])))

    def against_wall(name, values, errors, at_wall):
        wall[name] = (float(np.mean(values[bulk])), float(at_wall),
                      float(np.mean(np.abs(errors[bulk]))))

    def column(name, factor=1.0):
        return table[name].to_numpy() * factor, table[f"{name}_err"].to_numpy() * factor

    if geo in ("plane_shear", "shear_gravity"):
        shear, shear_err = column("sxy", -1.0)  # top wall driven along +x: sxy < 0
        scatter["sxy"] = spread(shear)
        against_wall("sxy", shear, shear_err, measured["wall_shear_stress"])
    if geo == "plane_shear":
        normal, normal_err = column("syy")
        scatter["syy"] = spread(normal)
        against_wall("syy", normal, normal_err, measured["wall_normal_stress"])
    if geo == "annular_shear":
        assert cg["kernel"] == "gaussian", cg  # the dilution below is the Gaussian's
        low, high = cg["span"]
        width = cg["width"]
        dilution = np.array([0.5 * (math.erf((r - low) / (width * math.sqrt(2)))
                                    - math.erf((r - high) / (width * math.sqrt(2)))) for r in q])
        factor = 2 * math.pi * q**2 / dilution
        s_rt = 0.5 * (table["srt"].to_numpy() + table["str"].to_numpy()) * factor
        s_rt_err = 0.5 * (table["srt_err"].to_numpy() + table["str_err"].to_numpy()) * factor
        scatter["r2_srt"] = spread(s_rt)
        scatter["srt_alone"] = spread(table["srt"].to_numpy())  # falls as 1/r^2: not uniform
        against_wall("torque", s_rt, s_rt_err, abs(measured["torque_inner"]))
    if geo == "vertical_chute":
        normal, normal_err = column("sxx")
        scatter["sxx"] = spread(normal)
        against_wall("sxx", normal, normal_err, measured["wall_normal_stress"])
    slope = None
    if geo in ("shear_gravity", "inclined_chute", "vertical_chute"):
        g = case["loading"]["gravity"]
        rho = table["rho"].to_numpy()
        if geo == "vertical_chute":
            # over every bin beyond the kernel's reach of the walls (2.5 widths; 2/3 of the
            # 16 d chute): the plug in the middle half alone gives too short a lever arm
            mass = np.cumsum(rho) * (q[1] - q[0])  # from the left wall
            low, high = cg["span"]
            inner = (q > low + 2.5 * cg["width"]) & (q < high - 2.5 * cg["width"])
            slope = -float(np.polyfit(mass[inner], table["sxy"].to_numpy()[inner], 1)[0] / g)
        else:
            if geo == "inclined_chute":
                g *= math.cos(math.radians(case["domain"]["theta_deg"]))
            normal = table["syy" if geo == "shear_gravity" else "szz"].to_numpy()
            above = np.cumsum(rho[::-1])[::-1] * (q[1] - q[0])
            slope = float(np.polyfit(above[bulk], normal[bulk], 1)[0] / g)
            # the normal stress less (plus) the weight above (below) is the top wall's (base's)
            error = table["syy_err" if geo == "shear_gravity" else "szz_err"].to_numpy()
            if geo == "shear_gravity":
                against_wall("syy", normal - g * above, error, measured["wall_normal_stress"])
            else:
                below = np.cumsum(rho) * (q[1] - q[0])
                against_wall("szz", normal + g * below, error, measured["wall_normal_stress"])
    return {"scatter": scatter, "wall": wall, "weight_slope": slope}


def _bulk(fields: pd.DataFrame, coordinate: str, span: tuple[float, float],
          margin: float) -> pd.DataFrame:
    """The bins at least ``margin`` d from both ends of the span (the calibration's bulk)."""
    q = fields[coordinate]
    return fields[(q >= span[0] + margin) & (q <= span[1] - margin)]


def _plane_shear_balance(name: str, bulk: pd.DataFrame, manifest: dict) -> None:
    """Momentum balance of steady plane shear without gravity: d(sigma_xy)/dy = 0 and
    d(sigma_yy)/dy = 0, so across the bulk -sigma_xy (stress compressive-positive,
    docs/contracts.md) is uniform and equal to the shear stress the top wall carries, sigma_yy
    to its normal stress
    (manifest ``measured``). Each bin must lie within 3 of its standard errors of the bulk mean;
    the bulk mean within 3 errors of the wall's, its error bounded by the mean of the bins' errors
    (the bins are correlated over the kernel width: sd of a mean <= mean of the sds)."""
    wall = manifest["measured"]
    for column, sign, wall_key in (("sxy", -1.0, "shear_stress_top"),
                                   ("syy", 1.0, "normal_stress_top")):
        values, errors = sign * bulk[column].to_numpy(), bulk[f"{column}_err"].to_numpy()
        assert np.all(errors > 0), (name, column)
        mean, error = values.mean(), errors.mean()
        worst = np.abs(values - mean) / errors
        assert worst.max() < 3.0, (name, column, "not uniform", worst.max())
        assert abs(mean - wall[wall_key]) < 3.0 * error, (name, column, mean, wall[wall_key],
                                                          error)


# geometry -> its momentum (or torque) balance on the coarse-grained fields: a ci case of a
# geometry without one fails the test (write its balance when the campaign gains the geometry)
BALANCES = {"plane_shear": _plane_shear_balance}  # beside field_balance, which every geometry has


@pytest.mark.slow
@pytest.mark.dem
def test_ci_campaign_end_to_end(tmp_path):
    """The CI campaign (every geometry in 2D, a 3D and a LIGGGHTS case) from the DEM runs to the
    report, in a temporary working directory: every case compared by both models; the
    coarse-grained stresses balance momentum or torque (field_balance, every geometry; plane
    shear also against the walls' stresses in the DEM manifest, BALANCES); each calibration
    case's bulk (I, mu) lies on the calibrated law within the errors."""
    args = ("--configfile", str(CI), "--directory", str(tmp_path), "--cores", "2")
    proc = snakemake(*args, timeout=1800)
    text = output(proc)
    assert proc.returncode == 0, text[-6000:]
    results = tmp_path / "results"
    config = yaml.safe_load(CI.read_text())
    names = [c["name"] for c in config["cases"]]
    summary = json.loads((results / "summary.json").read_text())
    assert sorted(summary["cases"]) == sorted(names)
    for name in names:
        manifest = json.loads((results / "cases" / name / "dem" / "manifest.json").read_text())
        assert manifest["status"] == "complete"
        # every case compared by both models (driven by the wall speed)
        for model in ("local", "nonlocal"):
            error = summary["cases"][name][model]["v_rel_l2"]
            assert error is not None and math.isfinite(error), (name, model, error)
        balance = field_balance(results / "cases" / name)
        # tiny runs (10-40 frames): the bin-to-bin scatter of a balanced stress is statistical,
        # <= ~20 % in 2D; the annulus' steady window (strain 2..4, 20 frames): r^2 s_rt within
        # a few % where s_rt itself falls by half across the bulk (1/r^2, r 5.3..7.6)
        if "r2_srt" in balance["scatter"]:
            assert balance["scatter"]["r2_srt"] < 0.05, (name, balance)
            assert balance["scatter"]["srt_alone"] > 4 * balance["scatter"]["r2_srt"], balance
        else:
            assert all(v < 0.3 for v in balance["scatter"].values()), (name, balance)
        # the field's stress is the wall's (within 3 standard errors and 2 % for the different
        # averaging windows: the wall over the whole measured phase)
        assert balance["wall"], (name, balance)
        for what, (field, at_wall, error) in balance["wall"].items():
            assert abs(field - at_wall) < 3 * error + 0.02 * abs(at_wall), (name, what, balance)
        if balance["weight_slope"] is not None:
            assert abs(balance["weight_slope"] - 1.0) < 0.2, (name, balance)
        measured = json.loads((results / "cases" / name / "fields.json").read_text())[
            "geometry_measured"]
        dimension = json.loads((results / "cases" / name / "fields.json").read_text())[
            "case"]["dimension"]
        low, high = (0.5, 0.9) if dimension == 2 else (0.35, 0.75)  # disks / spheres (walls)
        assert measured["H"] > 0 and low < measured["phi"] < high, (name, measured)
    calibration = json.loads((results / "calibration.json").read_text())
    assert 0.1 < calibration["mu_s"] < 0.5 and math.isfinite(calibration["mu_s_err"])
    assert calibration["law"] == "linear" and calibration["b"] > 0
    assert 0 < calibration["mu_s_err"] < 0.2 * calibration["mu_s"]  # an interval, not a guess
    # A measured on the campaign's fields (no fix), with an interval
    assert calibration["A_method"] != "fixed" and calibration["A_err"] > 0
    assert math.isfinite(calibration["A"]) and math.isfinite(calibration["A_err"])
    margin = float(config["calibration"]["wall_margin"])
    for name in names:
        case_dir = results / "cases" / name
        case = yaml.safe_load((case_dir / "case.yaml").read_text())
        if name not in calibration["local_cases"]:
            continue  # the other cases' balance is field_balance's (above): their bulks are narrow
        manifest = json.loads((case_dir / "dem" / "manifest.json").read_text())
        fields = pd.read_csv(case_dir / "fields.csv")
        meta = json.loads((case_dir / "fields.json").read_text())
        bulk = _bulk(fields, meta["coarse_graining"]["coordinate"],
                     meta["coarse_graining"]["span"], margin)
        assert len(bulk) >= 10, (name, len(bulk))
        if case["geometry"] in BALANCES:
            BALANCES[case["geometry"]](name, bulk, manifest)
        if name in calibration["local_cases"]:
            # its bulk (I, mu) on the calibrated linear law: |mu - mu_s - b I| within 3 errors
            # (mean bin errors, as above; the law's error <= mu_s_err + b_err I)
            inertial, mu = bulk["I"].mean(), bulk["mu"].mean()
            law = calibration["mu_s"] + calibration["b"] * inertial
            law_err = calibration["mu_s_err"] + calibration["b_err"] * inertial
            error = math.hypot(bulk["mu_err"].mean(), law_err)
            assert abs(mu - law) < 3.0 * error, (name, inertial, mu, law, error)
    report = results / "report.html"
    proc = snakemake(*args, "--report", str(report))
    assert proc.returncode == 0, output(proc)
    assert report.stat().st_size > 100_000
    keep = os.environ.get("KEEP_CI_RESULTS")  # copy the campaign out for a look, if asked
    if keep:
        shutil.copytree(results, keep, dirs_exist_ok=True)


def test_bad_config_value_named_by_the_schema(tmp_path):
    """A value of the wrong type stops at the schema, before any job, naming the case's key path
    and the value."""
    config = write_config(tmp_path, _set("cases.0.loading.wall_velocity", "fast"))
    proc = snakemake("-n", "--configfile", str(config), "--directory", str(tmp_path))
    assert proc.returncode != 0
    text = output(proc)
    assert "'fast' is not of type 'number'" in text, text
    assert "['cases'][0]['loading']['wall_velocity']" in text, text



# --- cluster profile, script logs ---------------------------------------------------------------

def test_slurm_profile_dry_run(tmp_path):
    """profiles/slurm (snakemake-executor-plugin-slurm) plans the CI campaign: DEM jobs as MPI
    tasks sized by the case, the other rules one CPU."""
    pytest.importorskip("snakemake_executor_plugin_slurm")
    proc = snakemake("--profile", str(ROOT / "profiles" / "slurm"), "-n", "--configfile", str(CI),
                     "--directory", str(tmp_path))
    text = output(proc)
    assert proc.returncode == 0, text
    assert job_counts(text) == expected_counts(CI)
    dem = re.findall(r"rule dem:\n(?:.*\n)*?\s+resources: (.*)", text)
    assert dem and all("tasks=1" in r and "cpus_per_task=1" in r for r in dem), dem
    # the annular cell (r 4..9: ~80 d^2 of disks ~ 100 grains) asks the 10-minute floor
    assert all(re.search(r"runtime=\d+", r) for r in dem)


def test_script_failure_traceback_in_log_and_terminal(tmp_path):
    """A `script:` that raises: its traceback is in its log and on snakemake's terminal output
    (workflow/scripts/_helpers.logged), and what it printed before is in both too."""
    scripts = tmp_path / "scripts"
    scripts.mkdir()
    shutil.copy(ROOT / "workflow" / "scripts" / "_helpers.py", scripts)
    (scripts / "fail.py").write_text(
        "from _helpers import logged\n"
        "with logged(snakemake):\n"
        "    print('step one done')\n"
        "    raise RuntimeError('broken input 42')\n")
    (tmp_path / "Snakefile").write_text(
        "rule fail:\n    output: 'out.txt'\n    log: 'fail.log'\n    script: 'scripts/fail.py'\n")
    proc = run([tool("snakemake"), "--snakefile", str(tmp_path / "Snakefile"), "--cores", "1",
                "--directory", str(tmp_path)], cwd=tmp_path)
    text = output(proc)
    assert proc.returncode != 0
    log = (tmp_path / "fail.log").read_text()
    for where in (log, text):
        assert "step one done" in where and "RuntimeError: broken input 42" in where
        assert "Traceback (most recent call last)" in where


# --- an interrupted DEM job ---------------------------------------------------------------------

KILL_CASE = {"name": "kill_me", "geometry": "plane_shear", "dimension": 2, "engine": "lammps",
             "grains": {"polydispersity": 0.2, "friction": 0.4, "restitution": 0.5,
                        "stiffness": 1.0e4},
             "material": {"d": 1.0, "rho_s": 1.0, "A": 0.7},
             "domain": {"H": 8, "L": 10}, "loading": {"pressure": 1.0, "wall_velocity": 1.6},
             "fluidity_bc": {"bottom": "neumann", "top": "neumann"},
             "run": {"strain": 3.0, "dumps": 30, "seed": 5}}


def steps_run(log: Path) -> int:
    """Time steps an engine log ran (its 'Loop time ... for N steps' lines)."""
    return sum(int(n) for n in re.findall(r"Loop time of .* for (\d+) steps", log.read_text()))


@pytest.mark.dem
def test_killed_dem_job_reruns_and_resumes(tmp_path):
    """A DEM job killed half way (SIGKILL to snakemake's whole process group, as a lost node or a
    scheduler's hard limit) after its case was edited: the old field table does not survive
    beside the half-rewritten dem/ directory, the next (dry) run wants dem and coarsegrain again,
    and the rerun continues the measured phase from its restart file, running fewer steps than
    the whole phase, to a complete run whose field table is of that run."""
    from dem_inputs.dumps import frame_steps

    config = {"results": "results", "cases": [KILL_CASE],
              "coarse_graining": {"kernel": "gaussian", "width": 1.0, "bins": 16,
                                  "skip_strain": 1.0},
              "calibration": {"law": "linear", "wall_margin": 2, "cases": ["kill_me"]},
              "dem": {"np": 1}}
    path = tmp_path / "kill.yaml"
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    case_dir = tmp_path / "results" / "cases" / "kill_me"
    dem, fields = case_dir / "dem", case_dir / "fields.csv"
    target = str(fields.relative_to(tmp_path))
    args = ("--configfile", str(path), "--directory", str(tmp_path), "--cores", "1", target)
    proc = snakemake(*args)
    assert proc.returncode == 0, output(proc)[-4000:]
    old_window = json.loads((case_dir / "fields.json").read_text())["window"]

    # the edited case (another wall speed) reruns dem; kill it once the measured phase has
    # written its first restart file (frame 10 of 30)
    edited = {**KILL_CASE, "loading": {"pressure": 1.0, "wall_velocity": 2.0}}
    path.write_text(yaml.safe_dump({**config, "cases": [edited]}, sort_keys=False))
    started = time.time()
    env = dict(os.environ, PYTHONUNBUFFERED="1", PATH=f"{BIN}{os.pathsep}{os.environ['PATH']}")
    job = subprocess.Popen([tool("snakemake"), "--snakefile", str(ROOT / "Snakefile"), *args],
                           cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL, start_new_session=True)
    restart = None
    try:
        while restart is None and job.poll() is None and time.time() < started + 300:
            time.sleep(0.05)
            fresh = [p for p in dem.glob("shear.restart.*") if p.name.split(".")[-1].isdigit()
                     and p.stat().st_mtime > started]
            restart = fresh[0] if fresh else None
    finally:
        if job.poll() is None:
            os.killpg(job.pid, signal.SIGKILL)
        job.wait()
    assert restart is not None, "the measured phase wrote no restart file before it ended"
    killed_at = int(restart.name.split(".")[-1])
    manifest = dem / "manifest.json"
    assert not manifest.exists() or json.loads(manifest.read_text())["status"] == "running"
    # (a) the old fields are gone, not left beside the half-rewritten run
    assert not fields.exists() and not (case_dir / "fields.json").exists()

    # (b) the next snakemake wants the DEM run and its coarse-graining again
    proc = snakemake("-n", *args)
    text = output(proc)
    assert proc.returncode == 0, text[-4000:]
    counts = job_counts(text)
    assert counts.get("dem") == 1 and counts.get("coarsegrain") == 1, counts

    # (c) the rerun continues from the restart and completes (a hard kill leaves Snakemake's
    # lock: `--unlock` first, as its message says)
    proc = snakemake("--unlock", *args)
    assert proc.returncode == 0, output(proc)[-4000:]
    proc = snakemake(*args)
    assert proc.returncode == 0, output(proc)[-4000:]
    done = json.loads(manifest.read_text())
    assert done["status"] == "complete" and done["wall_velocity"] == 2.0
    assert done["continued_from"]["step"] >= killed_at > 0, done.get("continued_from")
    total = done["measured_phase"]["end_step"]
    assert "continuing from shear.restart." in (tmp_path / "results" / "logs" / "dem" /
                                                 "kill_me.log").read_text()
    ran = steps_run(dem / "log.continue.lammps")
    assert ran == total - done["continued_from"]["step"] < total, (ran, total)
    assert done["checks"]["dump_frames"]["pass"]
    # the field table is of this run: its window ends at the run's end and holds every frame
    # from its start (the frames kept from before the kill and those run after)
    window = json.loads((case_dir / "fields.json").read_text())["window"]
    steps = frame_steps(dem / "dumps")
    assert len(steps) == KILL_CASE["run"]["dumps"] and max(steps) == total
    assert window["end_step"] == total and window["end_step"] != old_window["end_step"]
    assert window["frames"] == sum(s >= window["start_step"] for s in steps)
    assert json.loads((case_dir / "fields.json").read_text())["geometry_measured"][
        "wall_velocity"] == pytest.approx(2.0)
