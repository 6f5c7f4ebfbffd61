# GPS latency (issue 20): the H-infinity Kalman filter of unicycle_hinf_hinfkf fed (x, y)
# measured 50 ms (5 control periods) before they arrive, with 10 % of the samples lost and
# a 0.5 s outage at t = 8 s; the filter does not know.
vehicle: unicycle
duration: 20.0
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
disturbance:
  perturbations:
    - {kind: sensor_latency, delay: 0.05}
    - {kind: dropout, probability: 0.1, windows: [[8.0, 0.5]]}
    - {kind: outliers, rate: 0.01, size: 0.5}
