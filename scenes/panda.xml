<!--
  Franka Emika Panda, written for mjx_grasp from the robot's published facts:
  * kinematics: Franka's modified (Craig) Denavit-Hartenberg table
      joint  a_{i-1}   d_i     alpha_{i-1}
        1    0         0.333    0
        2    0         0       -pi/2
        3    0         0.316    pi/2
        4    0.0825    0        pi/2
        5   -0.0825    0.384   -pi/2
        6    0         0        pi/2
        7    0.088     0        pi/2
      flange 0         0.107    0
    Each body frame below is RotX(alpha) TransX(a) TransZ(d) of the table, and every joint turns about
    its body's z axis, so joint angles mean what they mean on the real robot.
    The hand is mounted at -45 deg about the flange z axis; the fingertip centre (TCP) is 0.1034 m
    along it.
  * joint position limits, velocity limits and torque limits: the Panda datasheet.
  * link masses, centres of mass and inertia tensors: the published identified dynamic model of the
    Panda (Gaz et al., IEEE RA-L 2019), in the same link frames.
  * hand: 0.73 kg; two slide fingers, 0 to 0.04 m each; continuous grasp force 70 N.

  Collision geometry is capsules only: MJX has collision routines for capsule against box, capsule
  and cylinder (it has none for box against cylinder), so every object in scenes/objects works.
  Only the hand and the fingers collide (class "collide"); the arm links are visual, which keeps the
  contact set small and MJX fast. Robot bodies have gravcomp="1": see the README, "Gravity
  compensation".
-->
<mujoco model="panda">
  <default>
    <default class="panda">
      <joint axis="0 0 1" armature="0.1" damping="0" limited="true"/>
      <geom type="capsule" contype="0" conaffinity="0" group="2" density="0" rgba="0.95 0.95 0.95 1"/>
      <motor ctrllimited="true"/>
      <default class="wrist">
        <joint armature="0.01"/>
      </default>
      <default class="collide">
        <!-- contype 2 / conaffinity 1: touches the object and the table, never the other finger -->
        <geom contype="2" conaffinity="1" group="2" condim="4" friction="1 0.02 0.0001"
              solref="0.01 1" solimp="0.95 0.99 0.001" rgba="0.2 0.2 0.2 1"/>
      </default>
      <default class="finger">
        <joint type="slide" axis="0 1 0" range="0 0.04" armature="0.05" damping="20"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="link0" childclass="panda">
      <inertial mass="0.629769" pos="-0.041018 -0.00014 0.049974"
                fullinertia="0.00315 0.00388 0.004285 8.2904e-07 0.00015 8.2299e-06"/>
      <geom fromto="0 0 0.03 0 0 0.28" size="0.06"/>
      <body name="link1" pos="0 0 0.333" gravcomp="1">
        <inertial mass="4.970684" pos="0.003875 0.002081 -0.04762"
                  fullinertia="0.70337 0.70661 0.0091170 -0.00013900 0.0067720 0.019169"/>
        <joint name="joint1" range="-2.8973 2.8973"/>
        <geom fromto="0 0 -0.19 0 0 -0.05" size="0.06"/>
        <body name="link2" quat="0.70710678 -0.70710678 0 0" gravcomp="1">
          <inertial mass="0.646926" pos="-0.003141 -0.02872 0.003495"
                    fullinertia="0.0079620 2.8110e-02 2.5995e-02 -3.925e-03 1.0254e-02 7.04e-04"/>
          <joint name="joint2" range="-1.7628 1.7628"/>
          <geom fromto="0 0 -0.06 0 -0.19 0" size="0.06"/>
          <body name="link3" pos="0 -0.316 0" quat="0.70710678 0.70710678 0 0" gravcomp="1">
            <inertial mass="3.228604" pos="2.7518e-02 3.9252e-02 -6.6502e-02"
                      fullinertia="3.7242e-02 3.6155e-02 1.0830e-02 -4.761e-03 -1.1396e-02 -1.2805e-02"/>
            <joint name="joint3" range="-2.8973 2.8973"/>
            <geom fromto="0 0 -0.12 0.0825 0 -0.02" size="0.055"/>
            <body name="link4" pos="0.0825 0 0" quat="0.70710678 0.70710678 0 0" gravcomp="1">
              <inertial mass="3.587895" pos="-5.317e-02 1.04419e-01 2.7454e-02"
                        fullinertia="2.5853e-02 1.9552e-02 2.8323e-02 7.796e-03 -1.332e-03 8.641e-03"/>
              <joint name="joint4" range="-3.0718 -0.0698"/>
              <geom fromto="0 0 0 -0.0825 0.12 0" size="0.055"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="0.70710678 -0.70710678 0 0" gravcomp="1">
                <inertial mass="1.225946" pos="-1.1953e-02 4.1065e-02 -3.8437e-02"
                          fullinertia="3.5549e-02 2.9474e-02 8.627e-03 -2.117e-03 -4.037e-03 2.29e-04"/>
                <joint name="joint5" class="wrist" range="-2.8973 2.8973"/>
                <geom fromto="0 0 -0.26 0 0 -0.02" size="0.05"/>
                <body name="link6" quat="0.70710678 0.70710678 0 0" gravcomp="1">
                  <inertial mass="1.666555" pos="6.0149e-02 -1.4117e-02 -1.0517e-02"
                            fullinertia="1.964e-03 4.354e-03 5.433e-03 1.09e-04 -1.158e-03 3.41e-04"/>
                  <joint name="joint6" class="wrist" range="-0.0175 3.7525"/>
                  <geom fromto="0 0 -0.03 0.088 0 0" size="0.05"/>
                  <body name="link7" pos="0.088 0 0" quat="0.70710678 0.70710678 0 0" gravcomp="1">
                    <inertial mass="0.735522" pos="1.0517e-02 -4.252e-03 6.1597e-02"
                              fullinertia="1.2516e-02 1.0027e-02 4.815e-03 -4.28e-04 -1.196e-03 -7.41e-04"/>
                    <joint name="joint7" class="wrist" range="-2.8973 2.8973"/>
                    <geom fromto="0 0 -0.02 0 0 0.09" size="0.045"/>
                    <body name="hand" pos="0 0 0.107" quat="0.92387953 0 0 -0.38268343" gravcomp="1">
                      <inertial mass="0.73" pos="-0.01 0 0.03" diaginertia="0.001 0.0025 0.0017"/>
                      <geom name="palm" class="collide" fromto="0 -0.085 0.035 0 0.085 0.035" size="0.025"/>
                      <site name="grip_site" pos="0 0 0.1034" size="0.006" rgba="1 0 0 1" group="1"/>
                      <body name="left_finger" pos="0 0 0.0584" gravcomp="1">
                        <inertial mass="0.015" pos="0 0.01 0.025" diaginertia="2.4e-06 2.4e-06 8e-07"/>
                        <joint name="finger_left" class="finger"/>
                        <geom fromto="0 0.018 0.005 0 0.012 0.035" size="0.008"/>
                        <geom name="left_pad" class="collide" fromto="0 0.008 0.033 0 0.008 0.057" size="0.008"/>
                      </body>
                      <body name="right_finger" pos="0 0 0.0584" quat="0 0 0 1" gravcomp="1">
                        <inertial mass="0.015" pos="0 0.01 0.025" diaginertia="2.4e-06 2.4e-06 8e-07"/>
                        <joint name="finger_right" class="finger"/>
                        <geom fromto="0 0.018 0.005 0 0.012 0.035" size="0.008"/>
                        <geom name="right_pad" class="collide" fromto="0 0.008 0.033 0 0.008 0.057" size="0.008"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- the mean opening of the two fingers; one position actuator drives it -->
    <fixed name="finger_split">
      <joint joint="finger_left" coef="0.5"/>
      <joint joint="finger_right" coef="0.5"/>
    </fixed>
  </tendon>

  <equality>
    <!-- the fingers are coupled, as the Franka hand's single drive couples them -->
    <joint joint1="finger_left" joint2="finger_right" polycoef="0 1 0 0 0" solref="0.005 1"/>
  </equality>

  <actuator>
    <!-- datasheet torque limits: 87 Nm for joints 1-4, 12 Nm for joints 5-7 -->
    <motor name="joint1" joint="joint1" class="panda" ctrlrange="-87 87"/>
    <motor name="joint2" joint="joint2" class="panda" ctrlrange="-87 87"/>
    <motor name="joint3" joint="joint3" class="panda" ctrlrange="-87 87"/>
    <motor name="joint4" joint="joint4" class="panda" ctrlrange="-87 87"/>
    <motor name="joint5" joint="joint5" class="panda" ctrlrange="-12 12"/>
    <motor name="joint6" joint="joint6" class="panda" ctrlrange="-12 12"/>
    <motor name="joint7" joint="joint7" class="panda" ctrlrange="-12 12"/>
    <!-- finger opening in metres; 70 N is the hand's continuous grasp force -->
    <position name="fingers" tendon="finger_split" kp="1000" ctrlrange="0 0.04" forcerange="-70 70"/>
  </actuator>
</mujoco>
