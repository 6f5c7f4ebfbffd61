# Ice in the turn (issue 20): the unicycle_hinf_hinfkf setup (the circle of radius 2 m at
# 1 m/s, H-infinity control on the H-infinity Kalman filter's estimate of GPS (x, y))
# crossing a 3 m patch of mu 0.05 (the ground's: 1) from 10 m along the circle on: the
# tyres slip sideways and the robot leaves the path by about 1 m, then comes back.
vehicle: unicycle
duration: 20.0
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
    - {kind: ice, at: 10.0, length: 3.0, width: 1.0, mu: 0.05}
