<!-- A test robot: a planar two-legged hopper on a vertical rail, two hybrid knees. It lives in the tests to show
     that a robot is one module plus one MJCF file: nothing in the engine, storage or CLI knows it. -->
<mujoco model="test_biped">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" iterations="2" ls_iterations="2" solver="Newton" cone="pyramidal"/>
  <default>
    <geom contype="0" conaffinity="0"/>
    <joint type="hinge" axis="0 1 0"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="body">
      <joint name="rail" type="slide" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="0.8" diaginertia="1e-3 1e-3 1e-3"/>
      <body name="L_thigh" pos="0 0.05 0">
        <joint name="L_hip" damping="0.01"/>
        <inertial pos="0 0 -0.06" mass="0.08" diaginertia="1e-4 1e-4 1e-5"/>
        <body name="L_shank" pos="0 0 -0.12">
          <joint name="L_knee" damping="0.05" range="0 2.6"/>
          <inertial pos="0 0 -0.06" mass="0.02" diaginertia="3e-5 3e-5 1e-6"/>
          <body name="L_foot" pos="0 0 -0.12">
            <inertial pos="0 0 0" mass="0.005" diaginertia="1e-7 1e-7 1e-7"/>
            <geom name="L_foot" type="sphere" size="0.01"/>
          </body>
        </body>
      </body>
      <body name="R_thigh" pos="0 -0.05 0">
        <joint name="R_hip" damping="0.01"/>
        <inertial pos="0 0 -0.06" mass="0.08" diaginertia="1e-4 1e-4 1e-5"/>
        <body name="R_shank" pos="0 0 -0.12">
          <joint name="R_knee" damping="0.05" range="0 2.6"/>
          <inertial pos="0 0 -0.06" mass="0.02" diaginertia="3e-5 3e-5 1e-6"/>
          <body name="R_foot" pos="0 0 -0.12">
            <inertial pos="0 0 0" mass="0.005" diaginertia="1e-7 1e-7 1e-7"/>
            <geom name="R_foot" type="sphere" size="0.01"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <pair geom1="L_foot" geom2="floor" condim="3" friction="1 1"/>
    <pair geom1="R_foot" geom2="floor" condim="3" friction="1 1"/>
  </contact>
  <equality>
    <joint joint1="L_hip" joint2="L_knee" polycoef="0 -0.5 0 0 0"/>
    <joint joint1="R_hip" joint2="R_knee" polycoef="0 -0.5 0 0 0"/>
  </equality>
</mujoco>
