# The road under the motorcycle (issue 20): the lane change of motorcycle_push (5 m/s,
# H-infinity control on the H-infinity Kalman filter) over a 3 cm bump 20 m along the path,
# a 5 m ice patch (mu 0.3, the ground's 1) from 40 m on, and 10 m of seeded random
# roughness (bumps of 0.5 m chord, up to 2 cm high) from 60 m on, placed on the reference
# path (harness/plants/road.py); the metrics' perturbations say where each landed.
vehicle: motorcycle
duration: 20
seed: 0
plant: {kind: mujoco, timestep: 0.001}
reference: {path: lane_change, speed: 5.0}
controller: {kind: hinf, rate_hz: 100, r: 1.0, rho: 10.0, q: [3, 3, 10, 10, 1, 1, 1], on_infeasible: raise_rho}
estimator:
  kind: hinf
  theta: 0.0
  measure: [x, y, phi_dot, v, delta]
  noise_std: [0.01, 0.01, 0.002, 0.01, 0.001]
  process_var: [0.01, 0.01, 0.001, 1.0e-5, 0.1, 0.01, 0.001]
  initial_std: 0.01
disturbance:
  perturbations:
    - {kind: bump, at: 20.0, height: 0.03, length: 0.5}
    - {kind: ice, at: 40.0, length: 5.0, mu: 0.3}
    - {kind: roughness, at: 60.0, length: 10.0, wavelength: 0.5, amplitude: 0.02}
