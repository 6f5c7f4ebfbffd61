# Table 7.4 of the seed: robustness of the motorcycle's tracking to a mass change.
# The true (MuJoCo) vehicle's mass is scaled by plant.mass_scale (1.3 = +30 %) while
# the H-infinity controller and the H-infinity Kalman filter keep the nominal model.
# Settings: a copy of scenarios/motorcycle_lane_change.yaml (lane change at 5 m/s on
# the MuJoCo plant, H-infinity control on the H-infinity Kalman filter's estimate,
# started on the reference), under its own name.
#
# Run as `unimoto sweep table_7_4_motorcycle_mass --jobs 2` (the shipped sweep, by name):
# 7 masses x 3 seeds = 21 runs; the seeds differ in the sensor noise.
# --grid KEY=V1,V2,... replaces an axis below or adds one; --seeds N replaces seeds.
grid:
  plant.mass_scale: [1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6]
seeds: 3
name: table_7_4_motorcycle_mass
vehicle: motorcycle
duration: 30
seed: 0
plant: {kind: mujoco, timestep: 0.001, mass_scale: 1.0}
reference: {path: lane_change, speed: 5.0}
controller: {kind: hinf, rate_hz: 100, r: 1.0, rho: 10.0, q: [3, 3, 10, 10, 1, 1, 1], on_infeasible: raise_rho}
estimator:
  kind: hinf
  theta: 0.0
  # RTK GPS (x, y) 1 cm, MEMS roll-rate gyro 2e-3 rad/s, wheel-speed encoder 0.01 m/s,
  # steering encoder 1e-3 rad; all at the control rate, seeded.
  measure: [x, y, phi_dot, v, delta]
  noise_std: [0.01, 0.01, 0.002, 0.01, 0.001]
  # Per-second variances: trust phi' = phi_dot (1e-5), let the roll-acceleration row
  # absorb the plant's roll mismatch (0.1; 10 lets phi drift, 1e-3 pulls phi to the model).
  process_var: [0.01, 0.01, 0.001, 1.0e-5, 0.1, 0.01, 0.001]
  initial_std: 0.01   # started on the reference, so the initial estimate is the true state
