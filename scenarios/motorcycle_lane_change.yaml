# Table 7.3 check: lane change at 5 m/s on the MuJoCo plant, H-infinity control on the
# H-infinity Kalman filter's estimate, started on the reference.
vehicle: motorcycle
duration: 30
seed: 0
plant: {kind: mujoco, timestep: 0.001}
reference: {path: lane_change, speed: 5.0}
controller: {kind: hinf, rate_hz: 100, r: 1.0, rho: 10.0, q: [1, 1, 10, 10, 1, 1, 1]}
estimator:
  kind: hinf
  measure: [x, y, phi_dot, v, delta]
  noise_std: [0.01, 0.01, 0.002, 0.01, 0.001]
  process_var: [0.01, 0.01, 0.001, 1.0e-5, 0.1, 0.01, 0.001]
  initial_std: 0.01
