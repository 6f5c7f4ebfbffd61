# Kanayama's kinematic tracking law (examples/kanayama.py) on the MuJoCo robot, on the
# default scenario's circle (radius 2 m, 1 m/s), started off the reference as it is.
# Run from the repository root with examples/ on the Python path:
#   PYTHONPATH=examples unimoto run examples/unicycle_circle_kanayama.yaml
name: unicycle_circle_kanayama
vehicle: unicycle
duration: 40.0
seed: 0
plant: {kind: mujoco, timestep: 0.001}
reference: {path: circle, speed: 1.0, size: 2.0}
initial_error: {x: 0.3, y: -0.3, theta: 0.2}
controller:
  kind: plugin
  factory: kanayama:make_controller
  rate_hz: 100
  params: {k_x: 1.0, k_y: 4.0, k_theta: 4.0}
estimator: {kind: none}
