# A sensor set that cannot work: a compass alone. Position never enters the
# measurements, so x and y are unobservable; the metrics carry a warning naming them.
vehicle: unicycle
duration: 20.0
seed: 3
plant: {kind: mujoco, timestep: 0.001}
reference: {path: circle, speed: 1.0}
controller: {kind: hinf, rate_hz: 100, r: 0.1, rho: 10.0, q: [10, 10, 10]}
estimator:
  kind: ekf
  measure: [theta]
  noise_std: [0.01]
