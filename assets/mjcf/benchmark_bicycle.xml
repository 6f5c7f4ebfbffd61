<!--
  The benchmark bicycle of Meijaard, Papadopoulos, Ruina and Schwab (2007), for checking the
  fidelity of MuJoCo's rolling contact against the published linearized eigenvalues.

  Four bodies: rear frame B (with rider, free joint), rear wheel R, front frame H (fork and
  handlebar, steer hinge) and front wheel F. Steering is free: no actuator, no damping, no
  armature, no joint friction. Only the two tyres collide, and only with the floor.

  Frames. The benchmark uses x forward, y to the right, z DOWN, origin at the rear contact.
  MuJoCo here uses x forward, y to the LEFT, z UP. The map is a half turn about x,
  (x, y, z)_bench -> (x, -y, -z), so a centre of mass (x, 0, z)_bench sits at (x, 0, -z) and the
  inertia tensor keeps Ixx, Iyy, Izz and flips the sign of Ixz (Ixy = Iyz = 0 by symmetry):
    B: IBxz = 2.4      -> ixz = -2.4
    H: IHxz = -0.00756 -> ixz = +0.00756
  (fullinertia = "ixx iyy izz ixy ixz iyz", tensor entries, about the centre of mass).

  Geometry (bench units m, kg, kg m^2): wheelbase w = 1.02, trail c = 0.08, steer axis tilt
  lambda = pi/10 (top of the axis leans back), rR = 0.3, rF = 0.35. The steer axis meets the
  ground at x = w + c = 1.10; its upward direction is (-sin lambda, 0, cos lambda).
  Masses and inertias are set by <inertial>; the geoms only shape the contact and the picture.

  Tyres are thin ellipsoids (half-sizes r, 0.0025, r): one contact point each, close to the
  benchmark's knife edge. The crown radius b^2 / r matters: the capsize eigenvalue at 5 m/s was
  -0.292 / -0.315 / -0.3205 / -0.3219 (published -0.3229) for half-widths b = 0.02 / 0.01 /
  0.005 / 0.0025 m (solref 2 ms, 0.5 ms step). Contact is stiff: solref 0.5 ms at a 0.25 ms
  step (the time constant is held at twice the step; halving both moved the caster from
  -14.113 to -14.096, published -14.078), solimp near 1, high friction, a noslip pass.
  condim 3: no torsional or rolling friction (point contact). The settled penetration under
  the weight is about 5e-8 m.
  MuJoCo averages solref/solimp of the two geoms in a contact, so the floor carries the same
  values (with the default floor solref 0.02 the mixed time constant was 11 ms and the slip
  modes fell to -190 1/s: caster -15.06, capsize -0.291).
  Linearization and mode identification: harness/plants_bicycle.py; checks:
  tests/test_benchmark_bicycle.py.
-->
<mujoco model="benchmark_bicycle">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.00025" gravity="0 0 -9.81" integrator="implicitfast" cone="elliptic"
          solver="Newton" iterations="100" tolerance="1e-12" noslip_iterations="20"
          noslip_tolerance="1e-12"/>

  <default>
    <geom contype="0" conaffinity="0" group="1" rgba="0.6 0.6 0.65 1"/>
    <joint damping="0" armature="0" frictionloss="0"/>
    <default class="tyre">
      <geom type="ellipsoid" contype="1" conaffinity="0" condim="3" friction="3 0 0"
            solref="0.0005 1" solimp="0.99 0.999 0.0001 0.5 2" group="0"
            rgba="0.1 0.1 0.1 1"/>
    </default>
  </default>

  <worldbody>
    <light pos="0 0 5" dir="0 0 -1"/>
    <!-- Same solref/solimp as the tyres: MuJoCo mixes those of the two geoms of a contact. -->
    <geom name="floor" type="plane" size="0 0 1" contype="0" conaffinity="1" condim="3"
          friction="3 0 0" solref="0.0005 1" solimp="0.99 0.999 0.0001 0.5 2" group="0"
          rgba="0.8 0.85 0.8 1"/>

    <!-- Rear frame B with rider. Body frame at the rear hub (0, 0, rR). -->
    <body name="rear_frame" pos="0 0 0.3">
      <freejoint name="root"/>
      <!-- (xB, zB)_bench = (0.3, -0.9) -> (0.3, 0, 0.9) world -> hub + (0.3, 0, 0.6) -->
      <inertial pos="0.3 0 0.6" mass="85" fullinertia="9.2 11 2.8 0 -2.4 0"/>
      <geom name="rider" type="sphere" size="0.12" pos="0.3 0 0.6" rgba="0.8 0.4 0.2 1"/>
      <geom name="rear_fork" type="capsule" size="0.015" fromto="0 0 0 0.3 0 0.6"/>
      <geom name="top_tube" type="capsule" size="0.015" fromto="0.3 0 0.6 0.9 0 0.45"/>

      <!-- Rear wheel R: mR = 2, (IRxx, IRyy) = (0.0603, 0.12), spin axis y. -->
      <body name="rear_wheel" pos="0 0 0">
        <joint name="rear_wheel" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 0" mass="2" diaginertia="0.0603 0.12 0.0603"/>
        <geom name="rear_tyre" class="tyre" size="0.3 0.0025 0.3"/>
      </body>

      <!-- Front frame H: body frame where the steer axis meets the ground, (w + c, 0, 0) world. -->
      <body name="front_frame" pos="1.10 0 -0.3">
        <joint name="steer" type="hinge" axis="-0.3090169943749474 0 0.9510565162951535"/>
        <!-- (xH, zH)_bench = (0.9, -0.7) -> (0.9, 0, 0.7) world -> (-0.2, 0, 0.7) here -->
        <inertial pos="-0.2 0 0.7" mass="4" fullinertia="0.05892 0.06 0.00708 0 0.00756 0"/>
        <geom name="steer_tube" type="capsule" size="0.015"
              fromto="-0.0927 0 0.2853 -0.2472 0 0.7608"/>
        <geom name="fork" type="capsule" size="0.012" fromto="-0.0927 0 0.2853 -0.08 0 0.35"/>
        <geom name="handlebar" type="capsule" size="0.012"
              fromto="-0.2472 -0.25 0.7608 -0.2472 0.25 0.7608"/>

        <!-- Front wheel F: mF = 3, (IFxx, IFyy) = (0.1405, 0.28); hub at (w, 0, rF) world. -->
        <body name="front_wheel" pos="-0.08 0 0.35">
          <joint name="front_wheel" type="hinge" axis="0 1 0"/>
          <inertial pos="0 0 0" mass="3" diaginertia="0.1405 0.28 0.1405"/>
          <geom name="front_tyre" class="tyre" size="0.35 0.0025 0.35"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
