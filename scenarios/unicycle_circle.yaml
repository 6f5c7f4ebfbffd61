# The default scenario: the seed's Sect. 7.2 on the MuJoCo differential-drive robot.
# Nonlinear H-infinity control (linearize, solve the ARE, apply the gain at 100 Hz)
# along a circle of radius 2 m at 1 m/s, started off the reference.
name: unicycle_circle
vehicle: unicycle
duration: 40.0
seed: 0
plant: {kind: mujoco, timestep: 0.001, mass_scale: 1.0}
reference: {path: circle, speed: 1.0, size: 2.0}
initial_error: {x: 0.3, y: -0.3, theta: 0.2}
controller:
  kind: hinf
  rate_hz: 100
  r: 0.1
  rho: 10.0
  q: [10, 10, 10]
  feedforward: true
  on_infeasible: raise_rho
  solver: fast
estimator: {kind: none}
