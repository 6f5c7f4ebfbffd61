# Beyond Table 7.4: a payload the controller does not know. plant.payload_kg welds a cube to
# the MuJoCo bike's frame at plant.payload_pos (default 0.35 m ahead of and 0.6 m above the
# rear axle: 0.9 m above the ground), which raises the centre of mass and moves it back
# (50 kg: h 0.55 -> 0.62 m, b 0.602 -> 0.552 m). A uniform mass_scale keeps both, which is
# why Table 7.4's sweep is flat. The H-infinity controller and the H-infinity Kalman filter
# keep the nominal (unloaded) model. Settings otherwise those of
# scenarios/motorcycle_lane_change.yaml, under their own name.
#
# Run as `unimoto sweep motorcycle_payload --jobs 2` (the shipped sweep, by name): 6 payloads
# x {filter, true state} x 3 seeds = 36 runs; the seeds differ in the sensor noise.
# --grid KEY=V1,V2,... replaces an axis below or adds one; --seeds N replaces seeds.
grid:
  plant.payload_kg: [0, 15, 30, 45, 60, 75]
  estimator.kind: [hinf, none]
seeds: 3
name: motorcycle_payload
vehicle: motorcycle
duration: 30
seed: 0
plant: {kind: mujoco, timestep: 0.001, payload_kg: 0.0, payload_pos: [0.35, 0.0, 0.6]}
reference: {path: lane_change, speed: 5.0}
controller: {kind: hinf, rate_hz: 100, r: 1.0, rho: 10.0, q: [3, 3, 10, 10, 1, 1, 1], on_infeasible: raise_rho}
estimator:
  kind: hinf
  theta: 0.0
  # RTK GPS (x, y) 1 cm, MEMS roll-rate gyro 2e-3 rad/s, wheel-speed encoder 0.01 m/s,
  # steering encoder 1e-3 rad; all at the control rate, seeded.
  measure: [x, y, phi_dot, v, delta]
  noise_std: [0.01, 0.01, 0.002, 0.01, 0.001]
  process_var: [0.01, 0.01, 0.001, 1.0e-5, 0.1, 0.01, 0.001]
  initial_std: 0.01   # started on the reference, so the initial estimate is the true state
