# Model-fidelity variant of motorcycle_overtake.yaml: the controller's, filter's and
# reference's model adds the wheels' gyroscopic torque and lean-steer curvature
# (controller.model_terms), which the seed's point-mass model omits.
# Table 7.3 check, overtake (out, 40 m alongside, back; the 32 s reference is cut at 30 s) at 5 m/s on the MuJoCo plant: nonlinear
# H-infinity control on the H-infinity Kalman filter's estimate, started on the reference.
# The same controller and filter settings in all four path scenarios.
vehicle: motorcycle
duration: 30
seed: 0
plant: {kind: mujoco, timestep: 0.001}
reference: {path: overtake, speed: 5.0}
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
