<!-- VARIANT of quadruped.xml (an identification option, docs/quadruped_identification.md): the FRONT legs' hip and
     knee axes are mirrored (0 -1 0), so the front knees point backwards and the hind knees forwards (all knees
     toward the body centre) instead of all knees forward. Everything else is quadruped.xml, generated from it.
     Solo-8-style quadruped (2.0 kg) for the hybrid-compliance drop test: a free-floating base and four 2-DoF
     legs (hip and knee hinges about the lateral axis, 0.16 m segments), dropped flat onto a floor.

     Link masses and inertias follow the open Solo description (example-robot-data solo.urdf; the diagonal of
     each inertia tensor, its small products of inertia dropped as in leg.xml). Solo-8's base is 1.433 kg
     (Ixx, Iyy, Izz = 0.00579, 0.01938, 0.02476 kg m^2); here it is scaled to 1.2556 kg so that the robot
     totals exactly 2.0 kg (2.0 - 4 x (0.1485 + 0.0307 + 0.0069)), and its inertia by the same factor
     1.2556/1.433 = 0.87621 (same shape, uniformly lighter).

     Knee torques (spring + delayed motor) are applied by mjxsweep through qfrc_applied; there are no actuators.
     Each hip is tied to its knee by an equality hip = -knee/2 (foot under the hip, as in leg.xml). -->
<mujoco model="solo8_quadruped_knees_inward">
  <compiler angle="radian" autolimits="true"/>
  <!-- 1 ms step as in leg.xml; CG with 10 iterations / 10 line-search steps instead of 2 / 4: with 2 / 4 the
       base height of the pitching landings (paper cases 4-7) is 9-190 mm off a converged MuJoCo C solve
       (100 iterations); with 10 / 10 at most 0.07 mm (docs/quadruped.md, scripts/quadruped_solver_check.py). -->
  <option timestep="0.001" iterations="10" ls_iterations="10" solver="CG" cone="pyramidal"/>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>
  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.75 0.85 0.95" rgb2="0.35 0.4 0.5" width="64" height="64"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.82 0.78" rgb2="0.7 0.7 0.66" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0"/>
  </asset>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.6 0.6 0.65 1"/>
    <default class="thigh">
      <joint type="hinge" axis="0 1 0" damping="0.01"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.16" size="0.012"/>
      <default class="thigh_front">
        <joint axis="0 -1 0"/>
      </default>
    </default>
    <default class="shank">
      <!-- knee flexion is positive; 0 = straight leg, 2.6 rad = mechanical stop (as in leg.xml). The stop is
           stiffened (time constant 4 ms instead of MuJoCo's 20 ms): with the default, a folding leg under the
           robot's weight pushes through it by tens of degrees. -->
      <joint type="hinge" axis="0 1 0" damping="0.05" range="0 2.6" solreflimit="0.004 1"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.16" size="0.008"/>
      <default class="shank_front">
        <joint axis="0 -1 0"/>
      </default>
    </default>
    <default class="foot">
      <geom type="sphere" size="0.012" rgba="0.2 0.2 0.2 1"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 -1 2.5" dir="0 0.4 -1" directional="true"/>
    <geom name="floor" type="plane" size="5 5 0.1" material="grid"/>
    <!-- fixed in the world, aimed at the base: the snapshots show the height above the floor -->
    <camera name="side" mode="targetbody" target="base" pos="1.1 -1.9 0.75"/>
    <body name="base" pos="0 0 0.4">
      <freejoint name="base"/>
      <inertial pos="0 0 0" mass="1.2556" diaginertia="0.0050733 0.0169808 0.0216948"/>
      <!-- collision shape of the base: the floor pair below detects (and stops) a base-floor impact -->
      <geom name="base" type="box" size="0.215 0.06 0.025" rgba="0.35 0.4 0.5 1"/>
      <!-- FL -->
      <body name="FL_thigh" pos="0.19 0.1046 0">
        <joint name="FL_hip" class="thigh_front"/>
        <inertial pos="0 0.019 -0.079" mass="0.1485" diaginertia="4.1107e-4 4.1193e-4 3.024e-5"/>
        <geom class="thigh"/>
        <body name="FL_shank" pos="0 0.03745 -0.16">
          <joint name="FL_knee" class="shank_front"/>
          <inertial pos="0 0.008 -0.089" mass="0.0307" diaginertia="1.2024e-4 1.2029e-4 2.16e-6"/>
          <geom class="shank"/>
          <body name="FL_foot" pos="0 0.008 -0.16">
            <inertial pos="0 0 0" mass="0.0069" diaginertia="5.7e-7 8.4e-7 5.3e-7"/>
            <geom name="FL_foot" class="foot"/>
          </body>
        </body>
      </body>
      <!-- FR (mirrored in y) -->
      <body name="FR_thigh" pos="0.19 -0.1046 0">
        <joint name="FR_hip" class="thigh_front"/>
        <inertial pos="0 -0.019 -0.079" mass="0.1485" diaginertia="4.1107e-4 4.1193e-4 3.024e-5"/>
        <geom class="thigh"/>
        <body name="FR_shank" pos="0 -0.03745 -0.16">
          <joint name="FR_knee" class="shank_front"/>
          <inertial pos="0 -0.008 -0.089" mass="0.0307" diaginertia="1.2024e-4 1.2029e-4 2.16e-6"/>
          <geom class="shank"/>
          <body name="FR_foot" pos="0 -0.008 -0.16">
            <inertial pos="0 0 0" mass="0.0069" diaginertia="5.7e-7 8.4e-7 5.3e-7"/>
            <geom name="FR_foot" class="foot"/>
          </body>
        </body>
      </body>
      <!-- HL -->
      <body name="HL_thigh" pos="-0.19 0.1046 0">
        <joint name="HL_hip" class="thigh"/>
        <inertial pos="0 0.019 -0.079" mass="0.1485" diaginertia="4.1107e-4 4.1193e-4 3.024e-5"/>
        <geom class="thigh"/>
        <body name="HL_shank" pos="0 0.03745 -0.16">
          <joint name="HL_knee" class="shank"/>
          <inertial pos="0 0.008 -0.089" mass="0.0307" diaginertia="1.2024e-4 1.2029e-4 2.16e-6"/>
          <geom class="shank"/>
          <body name="HL_foot" pos="0 0.008 -0.16">
            <inertial pos="0 0 0" mass="0.0069" diaginertia="5.7e-7 8.4e-7 5.3e-7"/>
            <geom name="HL_foot" class="foot"/>
          </body>
        </body>
      </body>
      <!-- HR (mirrored in y) -->
      <body name="HR_thigh" pos="-0.19 -0.1046 0">
        <joint name="HR_hip" class="thigh"/>
        <inertial pos="0 -0.019 -0.079" mass="0.1485" diaginertia="4.1107e-4 4.1193e-4 3.024e-5"/>
        <geom class="thigh"/>
        <body name="HR_shank" pos="0 -0.03745 -0.16">
          <joint name="HR_knee" class="shank"/>
          <inertial pos="0 -0.008 -0.089" mass="0.0307" diaginertia="1.2024e-4 1.2029e-4 2.16e-6"/>
          <geom class="shank"/>
          <body name="HR_foot" pos="0 -0.008 -0.16">
            <inertial pos="0 0 0" mass="0.0069" diaginertia="5.7e-7 8.4e-7 5.3e-7"/>
            <geom name="HR_foot" class="foot"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <pair geom1="FL_foot" geom2="floor" condim="3" friction="1 1"/>
    <pair geom1="FR_foot" geom2="floor" condim="3" friction="1 1"/>
    <pair geom1="HL_foot" geom2="floor" condim="3" friction="1 1"/>
    <pair geom1="HR_foot" geom2="floor" condim="3" friction="1 1"/>
    <pair geom1="base" geom2="floor" condim="3" friction="1 1"/>
  </contact>
  <equality>
    <!-- hip = -knee/2 keeps each foot under its hip (kinematic coupling, solved with the contact). Time constant
         4 ms instead of MuJoCo's default 20 ms: with the default the coupling yields by up to 26 deg in the
         paper's landings; with 4 ms by at most 2 deg (docs/quadruped.md). -->
    <joint joint1="FL_hip" joint2="FL_knee" polycoef="0 -0.5 0 0 0" solref="0.004 1"/>
    <joint joint1="FR_hip" joint2="FR_knee" polycoef="0 -0.5 0 0 0" solref="0.004 1"/>
    <joint joint1="HL_hip" joint2="HL_knee" polycoef="0 -0.5 0 0 0" solref="0.004 1"/>
    <joint joint1="HR_hip" joint2="HR_knee" polycoef="0 -0.5 0 0 0" solref="0.004 1"/>
  </equality>
</mujoco>
