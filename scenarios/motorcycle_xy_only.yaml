# The seed's Sect. 7.4.7 sensor set: only the rear contact's (x, y) from GPS. In the model
# x, y, psi, v, delta never depend on phi or phi_dot (docs/mathematics.md, Observability), so roll and roll rate
# are unobservable and roll is the unstable mode: the metrics' warnings name phi and
# phi_dot, and the run is expected to end early (the bike falls or the filter's open-loop
# roll estimate diverges): the documented impossibility. Otherwise as motorcycle_lane_change.
vehicle: motorcycle
duration: 30
seed: 0
plant: {kind: mujoco, timestep: 0.001}
reference: {path: lane_change, speed: 5.0}
controller: {kind: hinf, rate_hz: 100, r: 1.0, rho: 10.0, q: [3, 3, 10, 10, 1, 1, 1], on_infeasible: raise_rho}
estimator:
  kind: hinf
  theta: 0.0
  measure: [x, y]
  noise_std: [0.01, 0.01]
  process_var: [0.01, 0.01, 0.001, 1.0e-5, 0.1, 0.01, 0.001]
  initial_std: 0.01
