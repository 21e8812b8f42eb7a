# Tiny 2D annulus for bench_dem's time to steady state: tiny_annular (tests/data) sheared to strain 3
# with 30 frames (its strain-1 test run is too short: a slow wall fluctuation reads as a drift).
name: steady_annular
geometry: annular_shear
dimension: 2
engine: lammps
grains: {polydispersity: 0.2, friction: 0.4, restitution: 0.5, stiffness: 1.0e+4}
domain: {r_inner: 5, r_outer: 12}
loading: {pressure: 1.0, wall_omega: 0.1}
run: {strain: 3.0, dumps: 30, seed: 11, prepare_time: 20}
