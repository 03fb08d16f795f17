<!-- Solo-derived 2-DoF hybrid-compliant leg on a vertical rail (single-leg drop test).
     Masses and inertias of the links follow the open Solo descriptions (example-robot-data solo.urdf):
     0.1861 kg in the thigh (0.1485), shank (0.0307) and foot (0.0069); the rest of the 0.6 kg total,
     0.4139 kg, sits in the body at the hip. Knee torques (spring + delayed motor)
     are applied by mjxsweep through qfrc_applied; the model itself has no actuators. -->
<mujoco model="solo_leg">
  <compiler angle="radian" autolimits="true"/>
  <!-- 1 ms step; Newton capped at 2 iterations / 2 line-search steps: MJX stays within 0.031 mm of a converged
       MuJoCo C solve on this task, where CG with a 2 / 4 cap drifts by up to 9 mm in slow sagging landings. MJX's
       line search is done within 2 steps here (on the paper grid 3 and 4 steps give identical results, 2 moves 8
       final heights by at most 1.8 µm); MuJoCo C's needs 3 for the same accuracy, and the native backend converges
       anyway (docs/physics.md). The caps keep the vmapped solver short. -->
  <option timestep="0.001" iterations="2" ls_iterations="2" solver="Newton" cone="pyramidal"/>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.6 0.6 0.65 1"/>
  </default>
  <worldbody>
    <light pos="0 -1 1.5" dir="0 1 -1"/>
    <geom name="floor" type="plane" size="2 2 0.1" rgba="0.85 0.85 0.8 1"/>
    <body name="body" pos="0 0 0">
      <!-- the rail: the hip height is this joint's position (m) -->
      <joint name="rail" type="slide" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="0.4139" diaginertia="2e-4 2e-4 2e-4"/>
      <geom name="hip_housing" type="sphere" size="0.03" rgba="0.3 0.3 0.35 1"/>
      <body name="thigh" pos="0 0 0">
        <joint name="hip" type="hinge" axis="0 1 0" damping="0.01"/>
        <inertial pos="0 0.019 -0.079" mass="0.1485" diaginertia="4.1e-4 4.1e-4 3.0e-5"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.16" size="0.012"/>
        <body name="shank" pos="0 0 -0.16">
          <!-- knee flexion is positive; 0 = straight leg, 2.6 rad = mechanical stop -->
          <joint name="knee" type="hinge" axis="0 1 0" damping="0.05" range="0 2.6"/>
          <inertial pos="0 0.008 -0.089" mass="0.0307" diaginertia="1.2e-4 1.2e-4 1.0e-5"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.16" size="0.008"/>
          <body name="foot" pos="0 0 -0.16">
            <inertial pos="0 0 0" mass="0.0069" diaginertia="1e-6 1e-6 1e-6"/>
            <geom name="foot" type="sphere" size="0.012" rgba="0.2 0.2 0.2 1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <pair geom1="foot" geom2="floor" condim="3" friction="1 1"/>
  </contact>
  <equality>
    <!-- hip = -knee/2 keeps the foot under the hip (exact kinematic coupling, solved with the contact) -->
    <joint joint1="hip" joint2="knee" polycoef="0 -0.5 0 0 0"/>
  </equality>
</mujoco>
