# A pure-pursuit follower (examples/pure_pursuit.py) on the MuJoCo robot, on the default
# scenario's circle (radius 2 m, 1 m/s), started off the reference as it is.
# Run from the repository root with examples/ on the Python path:
#   PYTHONPATH=examples unimoto run examples/unicycle_circle_pure_pursuit.yaml
name: unicycle_circle_pure_pursuit
vehicle: unicycle
duration: 40.0
seed: 0
plant: {kind: mujoco, timestep: 0.001}
reference: {path: circle, speed: 1.0, size: 2.0}
initial_error: {x: 0.3, y: -0.3, theta: 0.2}
controller:
  kind: plugin
  factory: pure_pursuit:make_controller
  rate_hz: 100
  params: {lookahead_s: 0.5, v_max: 3.0}
estimator: {kind: none}
