# Sect. 7.2 control on Sect. 7.4.6 estimation: the nonlinear H-infinity controller on
# estimates from the H-infinity Kalman filter (theta = 0.005), GPS (x, y) 0.02 m.
vehicle: unicycle
duration: 40.0
seed: 2
plant: {kind: mujoco, timestep: 0.001}
reference: {path: circle, speed: 1.0}
initial_error: {x: 0.1, y: -0.1, theta: 0.05}
controller: {kind: hinf, rate_hz: 100, r: 0.1, rho: 10.0, q: [10, 10, 10]}
estimator:
  kind: hinf
  theta: 0.005
  measure: [x, y]
  noise_std: [0.02, 0.02]
