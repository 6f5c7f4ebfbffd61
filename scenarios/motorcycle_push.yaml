# A lateral push at the motorcycle's frame (the seat) on the lane change (issue 20):
# 30 N s sideways over 0.1 s at t = 10 s; H-infinity control on the H-infinity Kalman
# filter, as motorcycle_lane_change. d(t) is the .npz's d_wrench.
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
    - {kind: push, body: rear_frame, impulse: [0.0, 30.0, 0.0], start: 10.0, duration: 0.1}
