<!--
  unimoto: a differential-drive ("unicycle-type") robot, the true plant of Sects. 7.2 / 7.3.

  The chassis frame has its origin at the centre of the driven wheels' axle (the point whose
  (x, y) the paper's state reports, "the center of the rear wheels axis"), x forward, z up.
  Two driven wheels (radius 0.1 m, track 0.4 m) on hinges, one passive frictionless ball caster
  ahead of the axle. Only the tyres and the caster collide with the ground (DESIGN 4).

  Masses: chassis 12 kg (COM 0.1 m ahead of the axle), wheels 1 kg each: 14 kg in all.
  Units: m, kg, s, rad.
-->
<mujoco model="unicycle">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="implicitfast" cone="elliptic" gravity="0 0 -9.81"/>

  <default>
    <!-- Nothing collides unless it says so. -->
    <geom contype="0" conaffinity="0" condim="3" friction="1 0.005 0.0001"/>
    <default class="tyre">
      <!-- Ellipsoid tyre: one contact point, no scrub in turns; stiff contact for low creep.
           MuJoCo mixes the solref of the two geoms of a contact, so the ground carries the
           same 2 ms time constant (2x the physics step). Measured on the on-reference circle:
           ground at the default 0.02 s gave a steady heading error of 2.8 mrad (side slip),
           0.004 s on both 0.79 mrad, 0.002 s on both 0.28 mrad.
           priority="1": the tyre's contact parameters win over the ground's (the same values),
           so that an ice patch can set the tyre's friction alone (harness/plants/road.py). -->
      <geom type="ellipsoid" size="0.1 0.02 0.1" contype="1" conaffinity="0" condim="3"
            priority="1" friction="1 0.005 0.0001" solref="0.002 1" rgba="0.15 0.15 0.15 1"/>
    </default>
    <default class="caster">
      <!-- Frictionless ball: priority="1" makes its condim / friction win the pair. -->
      <geom type="sphere" size="0.03" contype="1" conaffinity="0" condim="1" priority="1"
            friction="0 0 0" solref="0.004 1" rgba="0.7 0.7 0.7 1"/>
    </default>
    <default class="drive">
      <!-- Wheel velocity servo: torque = kv (ctrl - qvel), limited to +-3 N m; a stiff
           loop (0.03 rad/s error saturates it) keeps the wheel-speed error small in turns. -->
      <velocity kv="100" forcerange="-3 3" ctrlrange="-60 60"/>
    </default>
  </default>

  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" directional="true"/>
    <!-- Same contact time constant as the tyres (see the tyre class). -->
    <geom name="ground" type="plane" size="0 0 0.05" contype="1" conaffinity="1"
          friction="1 0.005 0.0001" solref="0.002 1" rgba="0.85 0.85 0.8 1"/>

    <body name="chassis" pos="0 0 0.1">
      <freejoint name="root"/>
      <!-- Box chassis 0.5 x 0.3 x 0.1 m, 12 kg, centred 0.1 m ahead of and 0.05 m above the axle. -->
      <inertial pos="0.1 0 0.05" mass="12" diaginertia="0.1 0.26 0.34"/>
      <geom name="chassis_box" type="box" size="0.25 0.15 0.05" pos="0.1 0 0.05"
            rgba="0.2 0.45 0.8 1"/>
      <geom name="axle" type="capsule" fromto="0 -0.17 0 0 0.17 0" size="0.01"
            rgba="0.5 0.5 0.5 1"/>
      <site name="axle_centre" pos="0 0 0" size="0.01"/>
      <!-- Caster: ball of radius 0.03 m touching the ground 0.3 m ahead of the axle. -->
      <geom name="caster_post" type="cylinder" fromto="0.3 0 0 0.3 0 -0.04" size="0.008"
            rgba="0.5 0.5 0.5 1"/>
      <geom name="caster" class="caster" pos="0.3 0 -0.07"/>

      <body name="wheel_left" pos="0 0.2 0">
        <joint name="wheel_left" type="hinge" axis="0 1 0"/>
        <!-- Solid disc 1 kg, r = 0.1 m, width 0.04 m: I_axis = m r^2 / 2. -->
        <inertial pos="0 0 0" mass="1" diaginertia="0.00263 0.005 0.00263"/>
        <geom name="tyre_left" class="tyre"/>
        <geom name="hub_left" type="box" size="0.06 0.021 0.01" rgba="0.9 0.6 0.1 1"/>
      </body>
      <body name="wheel_right" pos="0 -0.2 0">
        <joint name="wheel_right" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 0" mass="1" diaginertia="0.00263 0.005 0.00263"/>
        <geom name="tyre_right" class="tyre"/>
        <geom name="hub_right" type="box" size="0.06 0.021 0.01" rgba="0.9 0.6 0.1 1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- ctrl: wheel angular speed [rad/s] about +y (positive rolls the robot forward along +x). -->
    <velocity name="drive_left" class="drive" joint="wheel_left"/>
    <velocity name="drive_right" class="drive" joint="wheel_right"/>
  </actuator>

  <sensor>
    <framepos name="axle_pos" objtype="site" objname="axle_centre"/>
    <framexaxis name="axle_xaxis" objtype="site" objname="axle_centre"/>
    <framelinvel name="axle_linvel" objtype="site" objname="axle_centre"/>
  </sensor>
</mujoco>
