<!--
  The planar 7-link walker of cgps (sim/src/robots/walker.rs, WalkerParams::default) in MJCF:
  a torso and two legs of thigh, shin and foot, the same lengths, radii, masses, joint limits,
  torque limits, armature (0.05 kg m^2), joint damping (0.5 N m s/rad) and friction (1), on a
  flat ground. The plane of motion is x-z (cgps: x-y). The root has three joints (x, z, angle)
  at the torso's centre, so n = 2 (3 + 6) = 18 and m = 6, as in cgps.

  MuJoCo's step is its own (soft contacts, one 0.01 s step) where cgps's is rapier2d's (two
  0.005 s sub-steps per 0.01 s step); the model is the same robot, not the same simulation.
  Hinge axes are -y so that positive angles turn counter-clockwise in the x-z plane seen
  from -y, as cgps's angles do in its x-y plane.
-->
<mujoco model="cgps-walker">
  <compiler angle="radian" inertiafromgeom="true"/>
  <option timestep="0.01" gravity="0 0 -9.81"/>
  <default>
    <joint type="hinge" axis="0 -1 0" armature="0.05" damping="0.5" limited="true"/>
    <!-- Links touch the ground but not each other (contype 1 meets only conaffinity 1). -->
    <geom type="capsule" contype="1" conaffinity="0" condim="3" friction="1 0.005 0.0001"/>
    <motor ctrllimited="true" gear="1"/>
  </default>
  <worldbody>
    <geom name="ground" type="plane" size="100 5 0.1" contype="0" conaffinity="1"/>
    <body name="torso" pos="0 0 1.25">
      <joint name="root_x" type="slide" axis="1 0 0" limited="false" armature="0" damping="0"/>
      <joint name="root_z" type="slide" axis="0 0 1" limited="false" armature="0" damping="0"/>
      <joint name="root_angle" limited="false" armature="0" damping="0"/>
      <geom name="torso" fromto="0 0 -0.25 0 0 0.25" size="0.08" mass="10"/>
      <body name="thigh_left" pos="0 0 -0.25">
        <joint name="hip_left" range="-1.0 2.0"/>
        <geom name="thigh_left" fromto="0 0 0 0 0 -0.45" size="0.06" mass="4"/>
        <body name="shin_left" pos="0 0 -0.45">
          <joint name="knee_left" range="-2.6 0.0"/>
          <geom name="shin_left" fromto="0 0 0 0 0 -0.45" size="0.05" mass="2.5"/>
          <body name="foot_left" pos="0 0 -0.45">
            <joint name="ankle_left" range="-0.8 0.8"/>
            <!-- Centre 0.05 m ahead of the ankle and 0.04 m below it, 0.22 m long. -->
            <geom name="foot_left" fromto="-0.06 0 -0.04 0.16 0 -0.04" size="0.04" mass="0.5"/>
          </body>
        </body>
      </body>
      <body name="thigh_right" pos="0 0 -0.25">
        <joint name="hip_right" range="-1.0 2.0"/>
        <geom name="thigh_right" fromto="0 0 0 0 0 -0.45" size="0.06" mass="4"/>
        <body name="shin_right" pos="0 0 -0.45">
          <joint name="knee_right" range="-2.6 0.0"/>
          <geom name="shin_right" fromto="0 0 0 0 0 -0.45" size="0.05" mass="2.5"/>
          <body name="foot_right" pos="0 0 -0.45">
            <joint name="ankle_right" range="-0.8 0.8"/>
            <geom name="foot_right" fromto="-0.06 0 -0.04 0.16 0 -0.04" size="0.04" mass="0.5"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="hip_left" joint="hip_left" ctrlrange="-150 150"/>
    <motor name="knee_left" joint="knee_left" ctrlrange="-150 150"/>
    <motor name="ankle_left" joint="ankle_left" ctrlrange="-60 60"/>
    <motor name="hip_right" joint="hip_right" ctrlrange="-150 150"/>
    <motor name="knee_right" joint="knee_right" ctrlrange="-150 150"/>
    <motor name="ankle_right" joint="ankle_right" ctrlrange="-60 60"/>
  </actuator>
</mujoco>
