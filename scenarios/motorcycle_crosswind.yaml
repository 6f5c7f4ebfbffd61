# Gusty crosswind on the motorcycle's frame during the lane change (issue 20): from
# t = 5 s, band-limited seeded random wind sideways, standard deviation 20 N, cutoff
# 0.5 Hz (a first-order low-pass of white noise, its own stream); H-infinity control on
# the H-infinity Kalman filter, as motorcycle_push. d(t) is the .npz's d_wrench.
vehicle: motorcycle
duration: 20
seed: 0
plant: {kind: mujoco, timestep: 0.001}
reference: {path: lane_change, speed: 5.0}
controller: {kind: hinf, rate_hz: 100, r: 1.0, rho: 10.0, q: [3, 3, 10, 10, 1, 1, 1], on_infeasible: raise_rho}
estimator:
  kind: hinf
  theta: 0.0
  measure: [x, y, phi_dot, v, delta]
  noise_std: [0.01, 0.01, 0.002, 0.01, 0.001]
  process_var: [0.01, 0.01, 0.001, 1.0e-5, 0.1, 0.01, 0.001]
  initial_std: 0.01
disturbance:
  perturbations:
    - {kind: gust, body: rear_frame, force: [0.0, 20.0, 0.0], start: 5.0, shape: random, frequency: 0.5}
