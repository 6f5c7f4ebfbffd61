<!--
  unimoto: a riderless motorcycle, the true plant of Sects. 7.4.2-7.4.7.

  Frames: x forward, y to the LEFT, z up. The rear frame has its origin at the rear axle centre,
  0.3 m above the ground (the rear tyre radius), and floats freely (free joint): nothing holds
  the roll, no training wheels, no hidden stabilizing force.

  Four bodies: rear frame (engine, tank, seat, beam, swingarm), rear wheel (hinge, driven by a
  velocity servo), fork (steering hinge, driven by a stiff position servo plus a velocity servo
  that carries the steering-rate set-point), front wheel (free hinge).

  Default geometry: wheelbase 1.4 m, tyre radius 0.3 m, zero trail and a vertical steering axis
  through the front axle, so the paper's point-mass model matches as closely as it can. The
  plant (harness/plants_motorcycle.py) edits the fork with mujoco.MjSpec for trail and head
  angle: it moves and tilts the body "fork" and shifts "front_wheel", "fork_left" and
  "fork_right" in the fork's frame.

  Masses: rear frame 170 kg (compact: CoM 0.56 m ahead of and 0.28 m above the rear axle),
  rear wheel 12 kg, fork 8 kg, front wheel 10 kg: 200 kg, CoM about 0.60 m ahead of the rear
  contact and 0.55 m above the ground. Masses and inertias are set by <inertial>; the geoms only
  shape the contacts and the picture.

  Collisions (DESIGN 4): the tyres are thin ellipsoids (one contact point, no flat tread that
  holds the bike up) and are the only geoms meant to touch the ground. The other geoms have
  contype 2 / conaffinity 0: they never collide with each other or with the tyres (a frame beam
  touching a wheel locked the steering in an earlier model), but they do collide with the ground
  (conaffinity 3), so that the plant can report "<geom> touched the ground" as a failure.
  Units: m, kg, s, rad.
-->
<mujoco model="motorcycle">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="implicitfast" cone="elliptic" gravity="0 0 -9.81"/>

  <default>
    <geom contype="2" conaffinity="0" condim="3" friction="1 0.005 0.0001"
          rgba="0.55 0.55 0.6 1"/>
    <joint damping="0" armature="0" frictionloss="0"/>
    <default class="tyre">
      <!-- Ellipsoid tyre, half-sizes (r, half-width, r); stiff contact for little creep.
           MuJoCo mixes the solref of the two geoms of a contact, so the ground carries the
           same 2 ms time constant (2x the physics step). Measured on the 20 m circle at 5 m/s
           (true state fed back): ground at the default 0.02 s with the tyres at 4 ms (12 ms
           mixed) left the frame 1.45 mrad off its path's heading; 2 ms on both, 0.14 mrad.
           priority="1": the tyre's contact parameters win over the ground's (the same values),
           so that an ice patch can set the tyre's friction alone (harness/plants/road.py). -->
      <geom type="ellipsoid" size="0.3 0.03 0.3" contype="1" conaffinity="0" condim="3"
            priority="1" friction="1 0.005 0.0001" solref="0.002 1" rgba="0.1 0.1 0.1 1"/>
    </default>
  </default>

  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="ground" type="plane" size="0 0 0.05" contype="1" conaffinity="3"
          friction="1 0.005 0.0001" solref="0.002 1" rgba="0.85 0.85 0.8 1"/>

    <body name="rear_frame" pos="0 0 0.3">
      <freejoint name="root"/>
      <inertial pos="0.56 0 0.28" mass="170" diaginertia="4 12 10"/>
      <geom name="engine" type="box" size="0.22 0.13 0.14" pos="0.56 0 0.2"
            rgba="0.25 0.25 0.3 1"/>
      <geom name="tank" type="ellipsoid" size="0.25 0.14 0.1" pos="0.75 0 0.45"
            rgba="0.75 0.1 0.1 1"/>
      <geom name="seat" type="box" size="0.28 0.12 0.04" pos="0.32 0 0.42"
            rgba="0.1 0.1 0.1 1"/>
      <geom name="beam" type="capsule" fromto="0.2 0 0.35 1.32 0 0.5" size="0.035"/>
      <geom name="swingarm_left" type="capsule" fromto="0 0.07 0 0.45 0.07 0.12" size="0.02"/>
      <geom name="swingarm_right" type="capsule" fromto="0 -0.07 0 0.45 -0.07 0.12"
            size="0.02"/>

      <body name="rear_wheel" pos="0 0 0">
        <joint name="rear_wheel" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 0" mass="12" diaginertia="0.4 0.75 0.4"/>
        <geom name="rear_tyre" class="tyre"/>
        <geom name="rear_hub" type="box" size="0.2 0.035 0.02" rgba="0.9 0.6 0.1 1"/>
      </body>

      <!-- Steering axis: vertical through the front axle (zero trail) by default. -->
      <body name="fork" pos="1.4 0 0">
        <joint name="steer" type="hinge" axis="0 0 1" armature="0.01"/>
        <inertial pos="0 0 0.3" mass="8" diaginertia="0.3 0.3 0.05"/>
        <geom name="fork_left" type="capsule" pos="0 0.09 0.3" size="0.022 0.3"/>
        <geom name="fork_right" type="capsule" pos="0 -0.09 0.3" size="0.022 0.3"/>
        <geom name="handlebar" type="capsule" fromto="0 -0.35 0.62 0 0.35 0.62" size="0.02"/>

        <body name="front_wheel" pos="0 0 0">
          <joint name="front_wheel" type="hinge" axis="0 1 0"/>
          <inertial pos="0 0 0" mass="10" diaginertia="0.35 0.65 0.35"/>
          <geom name="front_tyre" class="tyre"/>
          <geom name="front_hub" type="box" size="0.2 0.035 0.02" rgba="0.9 0.6 0.1 1"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- ctrl: rear wheel angular speed [rad/s] about +y relative to the frame (forward > 0);
         torque = kv (ctrl - qvel), limited to +-300 N m (about the rear tyre's grip). -->
    <velocity name="drive" joint="rear_wheel" kv="2000" forcerange="-300 300"/>
    <!-- ctrl: steering angle [rad] (positive left); torque = kp (ctrl - q). -->
    <position name="steer_pos" joint="steer" kp="4000" forcerange="-200 200"/>
    <!-- ctrl: steering rate [rad/s]; torque = kv (ctrl - qdot): damping around the rate set-point. -->
    <velocity name="steer_vel" joint="steer" kv="80" forcerange="-200 200"/>
  </actuator>
</mujoco>
