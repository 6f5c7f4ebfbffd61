# Fig. 7.4: the parallel-parking manoeuvre (forward, stop, reverse into the slot, stop)
# under H-infinity control on the MuJoCo robot. Below about 0.32 m/s rho = 10 is
# infeasible (min_rho ~ sqrt(q)/v), and at the stops (v = 0) every rho is;
# on_infeasible: hold keeps the last feasible gain there.
vehicle: unicycle
duration: 30.0
seed: 0
plant: {kind: mujoco, timestep: 0.001}
reference: {path: parking, speed: 0.5}
initial_error: {x: 0.05, y: -0.05, theta: 0.05}
controller: {kind: hinf, rate_hz: 100, r: 0.1, rho: 10.0, q: [10, 10, 10], on_infeasible: hold}
