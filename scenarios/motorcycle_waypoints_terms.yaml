# The fifth path of Sect. 7.4 (waypoints), on the MuJoCo plant with the model terms of the
# *_terms scenarios: nonlinear H-infinity control on the H-infinity Kalman filter's estimate,
# started on the reference, the same settings as the four Table 7.3 paths.
vehicle: motorcycle
duration: 30
seed: 0
plant: {kind: mujoco, timestep: 0.001}
reference:
  path: waypoints
  speed: 5.0
  # A country road smoothed into a C2 curve; the 30 s at 5 m/s drive 150 m of it, through
  # bends down to 28 m radius (lean up to 0.095 rad).
  waypoints: [[0, 0], [30, 0], [55, 8], [75, 25], [100, 30], [125, 20], [150, 22]]
controller: {kind: hinf, rate_hz: 100, r: 1.0, rho: 10.0, q: [3, 3, 10, 10, 1, 1, 1], on_infeasible: raise_rho, model_terms: [gyroscopic, crown, lean_steer]}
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
