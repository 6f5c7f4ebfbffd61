# Table 7.1 check: the circle path under H-infinity control, started on the
# reference (zero initial error, velocities included), mujoco plant.
vehicle: unicycle
duration: 40.0
seed: 0
plant: {kind: mujoco, timestep: 0.001}
reference: {path: circle, speed: 1.0}
controller: {kind: hinf, rate_hz: 100, r: 0.1, rho: 10.0, q: [10, 10, 10]}
