<!-- a ball of 3 cm radius and 80 g (not in the paper: one of the round shapes of the object family) -->
<mujoco model="sphere">
  <worldbody>
    <body name="object" pos="0 0 0.03">
      <freejoint name="object_joint"/>
      <geom name="object_geom" type="sphere" size="0.03" mass="0.08" rgba="0.9 0.45 0.1 1"
            contype="0" conaffinity="3" condim="3" friction="1 0.005 0.0001"/>
    </body>
  </worldbody>
</mujoco>
