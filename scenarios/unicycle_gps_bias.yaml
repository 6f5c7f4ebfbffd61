# A biased GPS (issue 20): the H-infinity Kalman filter of unicycle_ice fed x 0.2 m off
# from t = 5 s to 10 s; the filter does not know, so the robot follows the offset estimate
# (the true x error about -0.2 m in the window) and comes back after it.
vehicle: unicycle
duration: 15.0
seed: 0
plant: {kind: mujoco, timestep: 0.001}
reference: {path: circle, speed: 1.0}
initial_error: {x: 0.1, y: -0.1, theta: 0.05}
controller: {kind: hinf, rate_hz: 100, r: 0.1, rho: 10.0, q: [10, 10, 10]}
estimator:
  kind: hinf
  theta: 0.005
  measure: [x, y]
  noise_std: [0.02, 0.02]
disturbance:
  perturbations:
    - {kind: sensor_bias, offset: 0.2, start: 5.0, duration: 5.0, channels: [x]}
