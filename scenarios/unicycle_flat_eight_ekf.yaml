# Sect. 7.3.3: flatness-based control (eqs. 7.47-7.54) of the MuJoCo robot on the
# eight path, on estimates from the EKF; GPS (x, y) with 0.05 m noise at 100 Hz,
# same noise seed for the EKF and DKF runs.
vehicle: unicycle
duration: 40.0
seed: 1
plant: {kind: mujoco, timestep: 0.001}
reference: {path: eight, speed: 1.0}
initial_error: {x: 0.1, y: -0.1, theta: 0.05}
controller: {kind: flatness, rate_hz: 100, poles: [-2.0, -3.0], xi_min: 0.1}
estimator:
  kind: ekf
  measure: [x, y]
  noise_std: [0.05, 0.05]
  process_var: 0.001   # per second, per state (tuned on the eight: best of 1e-4..1e-1)
