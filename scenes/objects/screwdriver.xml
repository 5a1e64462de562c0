<!-- Table I, test 4: a screwdriver lying along the robot's reach (along x, so the fingers close across the handle), built from primitives:
     a 10 cm handle (capsule, r 1.5 cm) and a 10 cm steel shaft (capsule, r 4 mm). The body origin is
     the handle's centre, so the policy is sent to the part it can hold. -->
<mujoco model="screwdriver">
  <worldbody>
    <body name="object" pos="0 0 0.015">
      <freejoint name="object_joint"/>
      <geom name="object_geom" type="capsule" fromto="-0.05 0 0 0.05 0 0" size="0.015" mass="0.06"
            rgba="0.9 0.7 0.1 1" contype="0" conaffinity="3" condim="3" friction="1 0.005 0.0001"/>
      <geom name="object_shaft" type="capsule" fromto="0.05 0 -0.011 0.15 0 -0.011" size="0.004" mass="0.03"
            rgba="0.7 0.7 0.75 1" contype="0" conaffinity="3" condim="3" friction="1 0.005 0.0001"/>
    </body>
  </worldbody>
</mujoco>
