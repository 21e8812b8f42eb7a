# Default campaign: 2D disks in the three settings that tell the local mu(I) law and the nonlocal
# granular fluidity (NGF) model apart, with the local law calibrated on homogeneous runs:
#   * plane shear at three wall speeds (I = (V/H) d sqrt(rho_s/P) ~ 0.01, 0.03, 0.1; H = 20): the
#     homogeneous flows of the mu(I) calibration, where the two models coincide;
#   * annular shear at two inner-ring speeds (r 6..26): the shear stress falls as 1/r^2, below
#     mu_s P beyond r ~ r_inner sqrt(mu_wall/mu_s): the outer zone creeps, which the local law
#     cannot produce (a plug) and NGF can;
#   * plane shear under gravity (the stress ratio falls with depth, H = 24): creep below the
#     yielded upper layer.
# Expected wall clock on a 2-core machine (snakemake --cores 2): ~17 minutes, set by the DEM runs
# (estimate: ~14 minutes measured for the earlier run lengths, 2026-12-21, clean clone, 81 steps;
# annular_W0.2, 2132 disks, to strain 8 takes ~8.5 minutes alone, annular_W0.05 ~7.5).
# The annulus creeps beyond r ~ r_inner sqrt(mu_wall/mu_s): in annular_W0.2 the coarse-grained
# mu falls below mu_s (0.23) from r = 11.0 on, 74 % of the gap (mu 0.05 at the outer ring;
# gamma_dot 0.11 in the shear band, 4e-4 at r = 16, above 2 standard errors across the gap).
#
# Every case is deep_merge(defaults, geometry_defaults[geometry], case): mappings merge key by key,
# a case only lists what differs. A campaign given with `snakemake --configfile FILE` replaces this
# file (nothing is inherited); `--config key=value` edits single top-level keys of either (e.g.
# --config results=out/try1). Numbers in exponent form need a sign or a dot for YAML: 1.0e+4, not
# 1.0e4 (that is a string).

# Directory for every output, log and benchmark (relative to the working directory).
results: results

defaults:
  dimension: 2
  engine: lammps
  grains: {polydispersity: 0.2, friction: 0.4, restitution: 0.5, stiffness: 1.0e+4}
  material: {d: 1.0, rho_s: 1.0, A: 0.7}

geometry_defaults:
  plane_shear:
    domain: {H: 20, L: 30}
    loading: {pressure: 1.0}
    fluidity_bc: {bottom: neumann, top: neumann}
    run: {strain: 8.0, dumps: 80, seed: 12345}
  annular_shear:
    domain: {r_inner: 6, r_outer: 26}
    loading: {pressure: 1.0}
    fluidity_bc: {inner: neumann, outer: neumann}
    # averaged over strain 2..5 (annular_W0.2: 4..8, below)
    run: {strain: 5.0, dumps: 100, seed: 777, prepare_time: 30, transient_strain: 2.0}
  shear_gravity:
    domain: {H: 24, L: 30}
    loading: {pressure: 1.0, gravity: 0.05}
    fluidity_bc: {bottom: neumann, top: neumann}
    run: {strain: 6.0, dumps: 60, seed: 4711}

cases:
  - {name: plane_V0.2, geometry: plane_shear, loading: {wall_velocity: 0.2}}   # I ~ 0.01
  - {name: plane_V0.6, geometry: plane_shear, loading: {wall_velocity: 0.6}}   # I ~ 0.03
  # at V = 2 the velocity profile still drifts at strain 8 (one run, 2026-12-22): run to 16
  - {name: plane_V2.0, geometry: plane_shear, loading: {wall_velocity: 2.0},
     run: {strain: 16.0, dumps: 160}}   # I ~ 0.1
  # inner-ring speeds wall_omega r_inner = 0.3 and 1.2 (strain = wall speed t / gap)
  - {name: annular_W0.05, geometry: annular_shear, loading: {wall_omega: 0.05}}
  # steady only from strain 4 (run alone to strain 8, 2026-12-22: 511 s): averaged over 4..8
  - {name: annular_W0.2, geometry: annular_shear, loading: {wall_omega: 0.2},
     run: {strain: 8.0, dumps: 160, transient_strain: 4.0}}
  # weight 0.05 x 24 x phi ~ 0.95 P: the stress ratio halves from the top wall to the bottom
  - {name: gravity_V1.0, geometry: shear_gravity, loading: {wall_velocity: 1.0}}

# python -m coarsegrain profile ... --kernel --width --bins --skip-strain
# (a case's run.transient_strain overrides skip_strain; a case's coarse_graining: section overrides
# any of these for that case)
coarse_graining:
  kernel: gaussian
  width: 1.0
  bins: 80
  # 'auto': start at the steady window detected by the DEM stage (manifest steady_state);
  # a number: discard that strain instead
  skip_strain: auto

# python -m continuum calibrate <fields of these cases> --fix KEY=VALUE
calibration:
  law: linear
  wall_margin: 5
  cases: [plane_V0.2, plane_V0.6, plane_V2.0]
  # A measured on the fields of every case (direct xi extraction and inverse fit; fix: {A: ...}
  # pins it instead)
  method: both

# python -m dem_inputs run ... --np N (a case's run.np overrides; capped by --cores)
dem:
  np: 1
