# Default campaign: 2D plane shear under a constant wall pressure at four wall velocities that span
# nominal inertial numbers I = (V/H) d sqrt(rho_s/P) from ~0.01 to ~0.1 (here d = rho_s = P = 1,
# H = 30, so I ~ V/30; about 1250 disks per run). Every case is deep_merge(defaults, case): mappings merge key by key, a case only lists
# what differs. Sizes and strains are provisional: change domain.H / domain.L / run.strain below
# (and the wall velocities with H, to keep the same I range).
#
# A campaign given with `snakemake --configfile FILE` replaces this file (nothing is inherited);
# `--config key=value` edits single top-level keys of either (e.g. --config results=out/try1).
# Numbers in exponent form need a sign or a dot for YAML: 1.0e+4, not 1.0e4 (that is a string).

# Directory for every output, log and benchmark (relative to the working directory).
results: results

defaults:
  geometry: plane_shear
  dimension: 2
  engine: lammps
  grains: {polydispersity: 0.2, friction: 0.4, restitution: 0.5, stiffness: 1.0e+4}
  domain: {H: 30, L: 40}
  loading: {pressure: 1.0}
  material: {d: 1.0, rho_s: 1.0, A: 0.7}
  fluidity_bc: {bottom: neumann, top: neumann}
  run: {strain: 10.0, dumps: 100, seed: 12345}

cases:
  # strain 20 for the slowest run (its velocity profile still drifted at strain 10) and for the
  # fastest (its near-wall velocity wandered over the last windows of strain 10 in one realisation);
  # both run beside the others: the campaign's wall clock is still the V = 0.3 run
  - {name: plane_V0.3, loading: {wall_velocity: 0.3}, run: {strain: 20.0}}    # I ~ 0.01
  - {name: plane_V0.75, loading: {wall_velocity: 0.75}}  # I ~ 0.025
  - {name: plane_V1.5, loading: {wall_velocity: 1.5}}    # I ~ 0.05
  - {name: plane_V3.0, loading: {wall_velocity: 3.0}, run: {strain: 20.0}}    # I ~ 0.1

# python -m coarsegrain profile ... --kernel --width --bins --skip-strain
# (a case's run.transient_strain overrides skip_strain; a case's coarse_graining: section overrides
# any of these for that case)
coarse_graining:
  kernel: gaussian
  width: 1.0
  bins: 120
  # 'auto': start at the steady window detected by the DEM stage (manifest steady_state);
  # a number: discard that strain instead
  skip_strain: auto

# python -m continuum calibrate <fields of the cases of these geometries> --fix KEY=VALUE
calibration:
  law: linear
  wall_margin: 5
  geometries: [plane_shear]
  fix: {A: 0.7}

# python -m dem_inputs run ... --np N (a case's run.np overrides; capped by --cores)
dem:
  np: 1
