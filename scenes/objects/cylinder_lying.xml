<!-- a cylinder of 2.5 cm radius and 10 cm length lying along the robot's reach (along x, so the
     fingers close across its round side), 90 g (not in the paper: one of the object family) -->
<mujoco model="cylinder_lying">
  <worldbody>
    <body name="object" pos="0 0 0.025">
      <freejoint name="object_joint"/>
      <geom name="object_geom" type="cylinder" fromto="-0.05 0 0 0.05 0 0" size="0.025" mass="0.09"
            rgba="0.3 0.5 0.9 1" contype="0" conaffinity="3" condim="3" friction="1 0.005 0.0001"/>
    </body>
  </worldbody>
</mujoco>
