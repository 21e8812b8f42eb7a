# Wall-layer campaign (docs/calibration.md "Wall layers", issue 18): 2D plane shear between rough
# walls in a gap twice the default's (H = 40 d), at six wall speeds (bulk I = 0.002 - 0.16),
# coarse-grained with a narrow kernel (w = 0.5 d: ~22 kernel-independent samples across the
# gap). In the default campaign's H = 20 d the layers (l ~ 2-6 d) fill the gap and gamma_dot_b,
# gamma_dot_w/gamma_dot_b and l are degenerate; here the wall-layer fit of five of the six runs
# is determined (not V = 0.5: its bulk rate is not resolved).
# Expected wall clock on a 2-core machine (snakemake --cores 2): ~25 minutes, nearly all DEM
# (2026-12-22, clean clones: 29 min 43 s and 22 min 04 s with the set-up; V = 0.5 and 0.25,
# 16 and 22 min on one core each, are the slowest pair). Steps = strain H/(V dt) + prepare_time/dt
# (dt = 2.57e-4, 822 disks): 10 M for V = 0.25.
#   snakemake --configfile config/wall_layers.yaml
# The averaged strain is set by the time correlation of the profile (tau_int ~ 3 strain units at
# V = 4 and 8, 1 at V = 2).
# Stands alone: given with --configfile it replaces config/config.yaml (nothing is inherited).

results: results/wall_layers

defaults:
  dimension: 2
  engine: lammps
  grains: {polydispersity: 0.2, friction: 0.4, restitution: 0.5, stiffness: 1.0e+4}
  material: {d: 1.0, rho_s: 1.0, A: 0.7}

geometry_defaults:
  plane_shear:
    domain: {H: 40, L: 20}
    loading: {pressure: 1.0}
    fluidity_bc: {bottom: neumann, top: neumann}
    # H = 40 compacts slowly: the default prepare_time 10 sqrt(H) = 63 leaves the top wall moving
    # (preparation_settled 2.8 % of H > 1 %)
    run: {seed: 2015, prepare_time: 150}

cases:
  - {name: wl_V8, geometry: plane_shear, loading: {wall_velocity: 8.0},
     run: {strain: 36.0, dumps: 240}}
  # strain 24 left wl_V4's velocity profile drifting (window.steady false): 36
  - {name: wl_V4, geometry: plane_shear, loading: {wall_velocity: 4.0},
     run: {strain: 36.0, dumps: 240}}
  - {name: wl_V2, geometry: plane_shear, loading: {wall_velocity: 2.0},
     run: {strain: 20.0, dumps: 160}}
  # the low end of the I range, for the exponent of l/d against I (V = 16 loses grains: the
  # top wall lifts off)
  - {name: wl_V1, geometry: plane_shear, loading: {wall_velocity: 1.0},
     run: {strain: 20.0, dumps: 160}}
  # below the quasi-static I ~ 0.01: the bulk creeps at mu ~ mu_s (V = 0.5: its rate is not
  # resolved, the layers fill the gap; V = 0.25: bulk mu below mu_s, the layers set the flow)
  - {name: wl_V0.5, geometry: plane_shear, loading: {wall_velocity: 0.5},
     run: {strain: 20.0, dumps: 160}}
  - {name: wl_V0.25, geometry: plane_shear, loading: {wall_velocity: 0.25},
     run: {strain: 16.0, dumps: 128}}

coarse_graining:
  kernel: gaussian
  width: 0.5
  bins: 160
  # the velocity profile of a 40 d gap takes a few strain units to settle
  skip_strain: 4

calibration:
  law: linear
  wall_margin: 5
  cases: [wl_V8, wl_V4, wl_V2, wl_V1, wl_V0.5, wl_V0.25]
  method: both
  # plane shear alone measures A only through its wall layers: the NGF wall fluidity g_w at both
  # walls of every run fitted jointly with A (the NGF reading of the wall layers; 4 s)
  fit_wall_fluidity: [bottom, top]

dem:
  np: 1
