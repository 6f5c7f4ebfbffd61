# Actuator faults (issue 20) on the unicycle_circle setup: both wheel commands reach the
# robot 20 ms (2 control periods) late, the turn rate is at half strength over 8-12 s,
# and the speed command is stuck for a second at 15 s; nonlinear H-infinity control on
# the true state, which does not know. u_applied in the .npz is what the plant got.
vehicle: unicycle
duration: 20.0
seed: 0
plant: {kind: mujoco, timestep: 0.001}
reference: {path: circle, speed: 1.0}
initial_error: {x: 0.1, y: -0.1, theta: 0.05}
controller: {kind: hinf, rate_hz: 100, r: 0.1, rho: 10.0, q: [10, 10, 10]}
disturbance:
  perturbations:
    - {kind: actuator_latency, delay: 0.02}
    - {kind: actuator_weak, gain: 0.5, start: 8.0, duration: 4.0, channels: [omega]}
    - {kind: actuator_stuck, start: 15.0, duration: 1.0, channels: [v]}
