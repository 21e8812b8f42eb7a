# Flowing 2D vertical chute for bench_dem's time to steady state: tiny_vertical_chute (tests/data) with
# g = 0.15 (it flows; 0.09 arrests), time 150, 60 frames; starts from rest, steady from t ~ 60.
name: steady_vertical_chute
geometry: vertical_chute
dimension: 2
engine: lammps
grains: {polydispersity: 0.2, friction: 0.4, restitution: 0.5, stiffness: 1.0e+4}
domain: {W: 10, L: 12}
loading: {pressure: 1.0, gravity: 0.15}
run: {time: 150.0, dumps: 60, seed: 3, prepare_time: 20}
