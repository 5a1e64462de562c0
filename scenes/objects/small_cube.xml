<!-- Table I, test 2: a 4 cm cube -->
<mujoco model="small_cube">
  <worldbody>
    <body name="object" pos="0 0 0.02">
      <freejoint name="object_joint"/>
      <geom name="object_geom" type="box" size="0.02 0.02 0.02" mass="0.05" rgba="0.2 0.6 0.85 1"
            contype="0" conaffinity="3" condim="3" friction="1 0.005 0.0001"/>
    </body>
  </worldbody>
</mujoco>
