# The EKF written from scratch as a plugin (examples/gps_ekf.py) in place of the built-in
# one of the shipped unicycle_flat_circle_ekf: the same robot, path, controller, GPS noise
# and seed. Run from the repository root with examples/ on the Python path:
#   PYTHONPATH=examples unimoto run examples/unicycle_circle_gps_ekf.yaml
name: unicycle_circle_gps_ekf
vehicle: unicycle
duration: 40.0
seed: 1
plant: {kind: mujoco, timestep: 0.001}
reference: {path: circle, speed: 1.0}
initial_error: {x: 0.1, y: -0.1, theta: 0.05}
controller: {kind: flatness, rate_hz: 100, poles: [-2.0, -3.0], xi_min: 0.1}
estimator:
  kind: plugin
  factory: gps_ekf:make_estimator
  measure: [x, y]
  noise_std: [0.05, 0.05]
  params: {process_var: 0.001}   # per second, per state, as the shipped EKF's
