<!--
  kr2: a second test robot for keyrobot, built differently from the OP3 on purpose (tests/test_robot_body.py,
  tests/retarget/test_second_robot.py). Nothing in keyrobot knows its numbers: they are derived from this file.
  - mirrored joint axes: every right-side pitch, roll and yaw axis, and the head tilt, is the negated left one;
  - hip joints in three bodies whose origins differ (yaw above, roll behind, pitch beside the hip centre);
    shoulder pitch and roll axes 5 mm apart (they do not meet);
  - a two-box foot (heel box and toe box) centred under the ankle, 5 mm outward;
  - no sole, hand, pelvis or seat sites;
  - thigh 0.125, shank 0.120, ankle 0.035 above the sole, hips at y +/-0.040 and 0.030 below the torso origin,
    upper arm 0.100, forearm tip 0.113 from the elbow.
  Masses 3.025 kg in all (torso 1.3). Servo physics as the OP3's (XM430-W350 class).
-->
<mujoco model="kr2">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="kr2">
      <joint type="hinge" limited="true" damping="1.084" armature="0.045" frictionloss="0.03"/>
      <position kp="21.1" kv="0" forcerange="-5 5" inheritrange="1"/>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" rgba="0.3 0.3 0.35 1"/>
      </default>
      <default class="collision">
        <geom group="3" contype="1" conaffinity="1" condim="3" friction="0.9 0.005 0.0001"/>
        <default class="foot">
          <geom type="box" condim="4" friction="1.0 0.01 0.0001"/>
        </default>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="torso" childclass="kr2" pos="0 0 0.31">
      <freejoint name="root"/>
      <geom name="torso_collision" class="collision" type="box" pos="-0.01 0 0.07" size="0.05 0.05 0.07" mass="1.3"/>

      <body name="neck_link" pos="0 0 0.15">
        <joint name="head_pan" axis="0 0 1" range="-1.35 1.35"/>
        <geom class="visual" type="cylinder" size="0.012 0.01" mass="0.015"/>
        <body name="head_link" pos="0 0 0.03">
          <joint name="head_tilt" axis="0 -1 0" range="-0.82 1.0"/>
          <geom class="collision" type="box" pos="0 0 0.035" size="0.04 0.045 0.035" mass="0.13"/>
        </body>
      </body>

      <body name="l_shoulder_link" pos="0 0.065 0.12">
        <joint name="l_sho_pitch" axis="0 1 0" range="-3.09 1.0"/>
        <geom class="visual" type="cylinder" size="0.012 0.01" zaxis="0 1 0" pos="0 0.012 0" mass="0.015"/>
        <body name="l_upper_arm_link" pos="0.01 0.025 -0.005">
          <joint name="l_sho_roll" axis="1 0 0" range="-1.62 1.52"/>
          <geom class="collision" type="capsule" fromto="0 0.01 0 0 0.085 0" size="0.02" mass="0.17"/>
          <body name="l_forearm_link" pos="0 0.1 0">
            <joint name="l_el" axis="1 0 0" range="-0.79 0.12"/>
            <geom class="collision" type="capsule" fromto="0 0.02 0 0 0.1 0" size="0.013" mass="0.04"/>
          </body>
        </body>
      </body>

      <body name="r_shoulder_link" pos="0 -0.065 0.12">
        <joint name="r_sho_pitch" axis="0 -1 0" range="-1.0 3.09"/>
        <geom class="visual" type="cylinder" size="0.012 0.01" zaxis="0 1 0" pos="0 -0.012 0" mass="0.015"/>
        <body name="r_upper_arm_link" pos="0.01 -0.025 -0.005">
          <joint name="r_sho_roll" axis="-1 0 0" range="-1.62 1.52"/>
          <geom class="collision" type="capsule" fromto="0 -0.01 0 0 -0.085 0" size="0.02" mass="0.17"/>
          <body name="r_forearm_link" pos="0 -0.1 0">
            <joint name="r_el" axis="-1 0 0" range="-0.79 0.12"/>
            <geom class="collision" type="capsule" fromto="0 -0.02 0 0 -0.1 0" size="0.013" mass="0.04"/>
          </body>
        </body>
      </body>

      <body name="l_hip_yaw_link" pos="0 0.04 -0.005">
        <joint name="l_hip_yaw" axis="0 0 1" range="-0.74 0.74"/>
        <geom class="visual" type="cylinder" size="0.012 0.004" mass="0.015"/>
        <body name="l_hip_roll_link" pos="-0.02 0 -0.025">
          <joint name="l_hip_roll" axis="1 0 0" range="-0.47 0.74"/>
          <geom class="collision" type="box" pos="0.02 0 0" size="0.028 0.018 0.018" mass="0.17"/>
          <body name="l_thigh_link" pos="0.02 0.015 0">
            <joint name="l_hip_pitch" axis="0 1 0" range="-1.73 0.47"/>
            <geom class="collision" type="capsule" fromto="0 -0.015 -0.026 0 -0.015 -0.1" size="0.022" mass="0.11"/>
            <body name="l_shank_link" pos="0 0 -0.125">
              <joint name="l_knee" axis="0 1 0" range="-0.04 2.32"/>
              <geom class="collision" type="capsule" fromto="0 -0.015 -0.022 0 -0.015 -0.095" size="0.02" mass="0.04"/>
              <body name="l_ankle_link" pos="0 -0.015 -0.12">
                <joint name="l_ank_pitch" axis="0 1 0" range="-0.74 0.82"/>
                <geom class="collision" type="box" size="0.028 0.018 0.018" mass="0.17"/>
                <body name="l_foot_link">
                  <joint name="l_ank_roll" axis="1 0 0" range="-0.47 0.3"/>
                  <geom class="foot" pos="-0.035 0.005 -0.031" size="0.03 0.035 0.004" mass="0.03"/>
                  <geom class="foot" pos="0.03 0.005 -0.031" size="0.035 0.04 0.004" mass="0.03"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <body name="r_hip_yaw_link" pos="0 -0.04 -0.005">
        <joint name="r_hip_yaw" axis="0 0 -1" range="-0.74 0.74"/>
        <geom class="visual" type="cylinder" size="0.012 0.004" mass="0.015"/>
        <body name="r_hip_roll_link" pos="-0.02 0 -0.025">
          <joint name="r_hip_roll" axis="-1 0 0" range="-0.47 0.74"/>
          <geom class="collision" type="box" pos="0.02 0 0" size="0.028 0.018 0.018" mass="0.17"/>
          <body name="r_thigh_link" pos="0.02 -0.015 0">
            <joint name="r_hip_pitch" axis="0 -1 0" range="-0.47 1.73"/>
            <geom class="collision" type="capsule" fromto="0 0.015 -0.026 0 0.015 -0.1" size="0.022" mass="0.11"/>
            <body name="r_shank_link" pos="0 0 -0.125">
              <joint name="r_knee" axis="0 -1 0" range="-2.32 0.04"/>
              <geom class="collision" type="capsule" fromto="0 0.015 -0.022 0 0.015 -0.095" size="0.02" mass="0.04"/>
              <body name="r_ankle_link" pos="0 0.015 -0.12">
                <joint name="r_ank_pitch" axis="0 -1 0" range="-0.82 0.74"/>
                <geom class="collision" type="box" size="0.028 0.018 0.018" mass="0.17"/>
                <body name="r_foot_link">
                  <joint name="r_ank_roll" axis="-1 0 0" range="-0.47 0.3"/>
                  <geom class="foot" pos="-0.035 -0.005 -0.031" size="0.03 0.035 0.004" mass="0.03"/>
                  <geom class="foot" pos="0.03 -0.005 -0.031" size="0.035 0.04 0.004" mass="0.03"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="l_hip_yaw_link" body2="l_thigh_link"/>
    <exclude body1="r_hip_yaw_link" body2="r_thigh_link"/>
  </contact>

  <actuator>
    <position class="kr2" name="head_pan" joint="head_pan"/>
    <position class="kr2" name="head_tilt" joint="head_tilt"/>
    <position class="kr2" name="l_sho_pitch" joint="l_sho_pitch"/>
    <position class="kr2" name="l_sho_roll" joint="l_sho_roll"/>
    <position class="kr2" name="l_el" joint="l_el"/>
    <position class="kr2" name="r_sho_pitch" joint="r_sho_pitch"/>
    <position class="kr2" name="r_sho_roll" joint="r_sho_roll"/>
    <position class="kr2" name="r_el" joint="r_el"/>
    <position class="kr2" name="l_hip_yaw" joint="l_hip_yaw"/>
    <position class="kr2" name="l_hip_roll" joint="l_hip_roll"/>
    <position class="kr2" name="l_hip_pitch" joint="l_hip_pitch"/>
    <position class="kr2" name="l_knee" joint="l_knee"/>
    <position class="kr2" name="l_ank_pitch" joint="l_ank_pitch"/>
    <position class="kr2" name="l_ank_roll" joint="l_ank_roll"/>
    <position class="kr2" name="r_hip_yaw" joint="r_hip_yaw"/>
    <position class="kr2" name="r_hip_roll" joint="r_hip_roll"/>
    <position class="kr2" name="r_hip_pitch" joint="r_hip_pitch"/>
    <position class="kr2" name="r_knee" joint="r_knee"/>
    <position class="kr2" name="r_ank_pitch" joint="r_ank_pitch"/>
    <position class="kr2" name="r_ank_roll" joint="r_ank_roll"/>
  </actuator>

  <keyframe>
    <!-- stand: hip pitch 0.3 forward, knee 0.8, ankle 0.5 (signs follow the mirrored axes), feet flat; arms down.
         Base height 0.03 + 0.125 cos(0.3) + 0.120 cos(0.5) + 0.035 = 0.2897270 puts the soles on z = 0. -->
    <key name="stand"
      qpos="0 0 0.2897270 1 0 0 0
            0 0
            -0.3 -1.3 -0.3
            0.3 -1.3 -0.3
            0 0 -0.3 0.8 -0.5 0
            0 0 0.3 -0.8 0.5 0"
      ctrl="0 0
            -0.3 -1.3 -0.3
            0.3 -1.3 -0.3
            0 0 -0.3 0.8 -0.5 0
            0 0 0.3 -0.8 0.5 0"/>
  </keyframe>
</mujoco>
