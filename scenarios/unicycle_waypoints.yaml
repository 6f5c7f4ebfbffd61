# A path given as waypoints, smoothed into a C2 curve and driven at 0.8 m/s.
vehicle: unicycle
duration: 40.0
seed: 0
plant: {kind: mujoco, timestep: 0.001}
reference:
  path: waypoints
  speed: 0.8
  waypoints: [[0, 0], [4, 1], [8, 4], [10, 9], [7, 13], [2, 14], [-2, 11]]
initial_error: {x: 0.1, y: -0.1, theta: 0.1}
controller: {kind: hinf, rate_hz: 100, r: 0.1, rho: 10.0, q: [10, 10, 10]}
