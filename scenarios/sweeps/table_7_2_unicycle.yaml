# Table 7.2 of the seed: tracking RMSE of the unicycle in motion under external
# disturbances, path 1 (circle) and path 2 (eight), nonlinear H-infinity control on
# the MuJoCo differential-drive robot, started on the reference (no initial error).
#
# The disturbance: white Gaussian noise added to the applied input (v, omega) at every
# control step (100 Hz, held over the step), std 0.05 m/s on the forward speed and
# 0.05 rad/s on the turn rate, drawn from the scenario's seed. Physically: wheel slip
# and motor-torque ripple, ground unevenness and gusts that make the wheels deliver a
# speed and a turn rate other than the commanded ones. The controller does not know it.
#
# Run as `unimoto sweep table_7_2_unicycle --jobs 2` (the shipped sweep, by name): 2 paths x
# 3 seeds = 6 runs; mean and std of each RMSE over the seeds.
# --grid KEY=V1,V2,... replaces an axis below or adds one; --seeds N replaces seeds.
grid:
  reference.path: [circle, eight]
seeds: 3
name: table_7_2_unicycle
vehicle: unicycle
duration: 40.0
seed: 0
plant: {kind: mujoco, timestep: 0.001, mass_scale: 1.0}
reference: {path: circle, speed: 1.0}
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
disturbance:
  input_noise_std: [0.05, 0.05]   # [m/s, rad/s] on the applied (v, omega)
