# No feedback (controller.kind none): the inputs are the lane-change reference's
# feedforward u* only. Roll is unstable (about sqrt(g/h) = 4.2 1/s), so the MuJoCo
# motorcycle falls: status fell.
vehicle: motorcycle
duration: 30
seed: 0
plant: {kind: mujoco, timestep: 0.001}
reference: {path: lane_change, speed: 5.0}
controller: {kind: none, rate_hz: 100}
