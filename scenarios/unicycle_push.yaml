# A lateral push on the MuJoCo robot's chassis (issue 20): 20 N s to the left over 50 ms
# at t = 10 s, on the unicycle_circle setup (circle R = 2 m at 1 m/s, nonlinear
# H-infinity control on the true state). d(t) is the .npz's d_wrench.
vehicle: unicycle
duration: 20.0
seed: 0
plant: {kind: mujoco, timestep: 0.001}
reference: {path: circle, speed: 1.0}
initial_error: {x: 0.1, y: -0.1, theta: 0.05}
controller: {kind: hinf, rate_hz: 100, r: 0.1, rho: 10.0, q: [10, 10, 10]}
disturbance:
  perturbations:
    - {kind: push, body: chassis, impulse: [0.0, 20.0, 0.0], start: 10.0, duration: 0.05}
