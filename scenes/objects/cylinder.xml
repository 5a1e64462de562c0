<!-- Table I, test 3: a cylinder of 3 cm radius and 3 cm height, standing -->
<mujoco model="cylinder">
  <worldbody>
    <body name="object" pos="0 0 0.015">
      <freejoint name="object_joint"/>
      <geom name="object_geom" type="cylinder" size="0.03 0.015" mass="0.08" rgba="0.2 0.75 0.3 1"
            contype="0" conaffinity="3" condim="3" friction="1 0.005 0.0001"/>
    </body>
  </worldbody>
</mujoco>
