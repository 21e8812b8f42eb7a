# Tiny 2D annular shear under stress control (tests/test_dem_geometries.py): the tiny annulus
# (rings at r = 5 and 12, ~300 disks) with the inner ring driven by the torque of the shear
# stress tau = 0.6 P at r_inner instead of a rotation rate; it starts at the local law's Omega_0.
name: tiny_annular_stress
geometry: annular_shear
dimension: 2
engine: lammps
grains: {polydispersity: 0.2, friction: 0.4, restitution: 0.5, stiffness: 1.0e+4}
domain: {r_inner: 5, r_outer: 12}
loading: {pressure: 1.0, shear_stress: 0.6}
material: {d: 1.0, rho_s: 1.0, mu_s: 0.28, b: 1.0, A: 0.7}
run: {time: 25.0, dumps: 20, seed: 11, prepare_time: 20}
