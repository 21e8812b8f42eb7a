# Steady 2D inclined chute for bench_dem's time to steady state: long_inclined_chute (tests/data) run
# for 320 sqrt(d/g): it starts from rest and is steady from t ~ 96 (docs/dem.md "Steady state").
name: steady_inclined_chute
geometry: inclined_chute
dimension: 2
engine: lammps
grains: {polydispersity: 0.2, friction: 0.4, restitution: 0.5, stiffness: 1.0e+4}
domain: {H: 8, L: 16, theta_deg: 22}
loading: {gravity: 1.0}
run: {time: 320.0, dumps: 320, seed: 5, prepare_time: 20}
