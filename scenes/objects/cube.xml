<!-- the nominal object: a 6 cm cube of 100 g (the paper's nominal part) -->
<mujoco model="cube">
  <worldbody>
    <body name="object" pos="0 0 0.03">
      <freejoint name="object_joint"/>
      <geom name="object_geom" type="box" size="0.03 0.03 0.03" mass="0.1" rgba="0.85 0.2 0.2 1"
            contype="0" conaffinity="3" condim="3" friction="1 0.005 0.0001"/>
    </body>
  </worldbody>
</mujoco>
