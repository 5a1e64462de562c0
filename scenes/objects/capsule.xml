<!-- a standing capsule, 2.5 cm radius, 9 cm tall, 70 g (not in the paper: a tall round shape of the
     object family) -->
<mujoco model="capsule">
  <worldbody>
    <body name="object" pos="0 0 0.045">
      <freejoint name="object_joint"/>
      <geom name="object_geom" type="capsule" size="0.025 0.02" mass="0.07" rgba="0.55 0.3 0.8 1"
            contype="0" conaffinity="3" condim="3" friction="1 0.005 0.0001"/>
    </body>
  </worldbody>
</mujoco>
