<!--
  The training scene: the Panda mounted on a table (its base at the table top, z = 0), the nominal
  6 cm cube in front of it, and the paper's fixed start as the keyframe "home".
  Timestep 2 ms (500 Hz), as in the paper. The table top is a plane for collisions (cheap in MJX);
  the box beneath it is only drawn, and mjx_grasp ends an episode when the object leaves its extent.
  Other objects (scenes/objects/*.xml) replace the body "object" through mjx_grasp.scene.
-->
<mujoco model="panda_lift">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="Euler" cone="pyramidal" iterations="5" ls_iterations="8">
    <flag eulerdamp="disable"/>
  </option>
  <size memory="2M"/>
  <visual>
    <global offwidth="640" offheight="480" azimuth="150" elevation="-25"/>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3"/>
  </visual>
  <statistic center="0.4 0 0.2" extent="0.9"/>

  <include file="panda.xml"/>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.55 0.45 0.35" rgb2="0.5 0.4 0.3" width="256" height="256"/>
    <material name="table" texture="grid" texrepeat="6 6"/>
  </asset>

  <worldbody>
    <light pos="0.4 0 1.5" dir="0 0 -1" directional="true"/>
    <!-- table top: x 0.1..1.0 m, y -0.5..0.5 m (mjx_grasp.scene.TABLE_EXTENT) -->
    <geom name="table" type="plane" pos="0.55 0 0" size="0.45 0.5 0.01" material="table"
          contype="1" conaffinity="2" condim="3" friction="1 0.005 0.0001"/>
    <geom name="table_body" type="box" pos="0.55 0 -0.02" size="0.45 0.5 0.0199" contype="0"
          conaffinity="0" rgba="0.45 0.35 0.25 1"/>
    <!-- drawn only: the pedestal the arm stands on, beside the table -->
    <geom name="pedestal" type="box" pos="-0.01 0 -0.21" size="0.11 0.11 0.21" contype="0"
          conaffinity="0" rgba="0.3 0.3 0.32 1"/>
    <camera name="front" pos="1.35 0.0 0.55" xyaxes="0 1 0 -0.35 0 1"/>

    <body name="object" pos="0.5 0 0.03">
      <freejoint name="object_joint"/>
      <geom name="object_geom" type="box" size="0.03 0.03 0.03" mass="0.1" rgba="0.85 0.2 0.2 1"
            contype="0" conaffinity="3" condim="3" friction="1 0.005 0.0001"/>
    </body>
  </worldbody>

  <keyframe>
    <!-- the paper's fixed start: Franka's "ready" pose, gripper open, cube at rest -->
    <key name="home"
         qpos="0 -0.785398 0 -2.356194 0 1.570796 0.785398 0.04 0.04  0.5 0 0.03 1 0 0 0"
         ctrl="0 0 0 0 0 0 0 0.04"/>
  </keyframe>
</mujoco>
