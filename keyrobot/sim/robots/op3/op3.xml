<!--
  keyrobot default robot: an OP3-class humanoid (ROBOTIS OP3 kinematics and masses), primitive geoms only.
  Authored from /work/shared/facts/op3.md; every decision that is not a fact is marked "decided" and is
  documented in README.md next to this file.

  Frames: torso frame = body_link, x forward, y left, z up; zero pose = legs straight, arms straight out sideways.

  Joint axis convention (decided): the SAME axis for left and right joints, expressed in the torso frame:
    pitch joints (head_tilt, *_sho_pitch, *_hip_pitch, *_knee, *_ank_pitch)  about +y
    roll joints  (*_sho_roll, *_el, *_hip_roll, *_ank_roll)                     about +x
    yaw joints   (head_pan, *_hip_yaw)                                          about +z
  Consequences: positive pitch has the same physical meaning on both sides (knee > 0 = flexion on both legs,
  hip_pitch < 0 = thigh forward, ank_pitch > 0 = toes down, head_tilt > 0 = look down); roll and yaw follow the
  right-hand rule about the torso axes, so mirroring a left motion onto the right negates roll and yaw
  (e.g. hip_roll > 0 = abduction on the left leg, adduction on the right leg).
  The real OP3 mounts its servos mirrored; the per-servo direction signs that map this convention onto the
  servos live in configs/robots/op3.toml (sign = +1 where this axis equals the OP3 description's axis).

  Servo physics (XM430-W350 at 12 V), written once in the op3 default class:
    position actuator kp = 21.1 N m/rad, kv = 0 (joint damping 1.084 N m s/rad already damps the servo;
    no extra kv was needed for stability), forcerange +/-5 N m (value of the identified public model; the
    datasheet stall torque is 4.1 N m at 12 V, so 5 N m is an optimistic ceiling: safety checks should
    compare actuator torque against 4.1 N m), armature 0.045 kg m^2, frictionloss 0.03 N m.
    Control ranges come from the joint ranges (inheritrange="1").
  Joint ranges: derived in README.md (human-like range, self-collision sweep of this model, 0.05 rad margin).
-->
<mujoco model="op3">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="op3">
      <joint type="hinge" limited="true" damping="1.084" armature="0.045" frictionloss="0.03"/>
      <position kp="21.1" kv="0" forcerange="-5 5" inheritrange="1"/>
      <site group="5" type="sphere" size="0.006" rgba="1 0.3 0.3 1"/>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" mass="0" material="op3_dark"/>
        <default class="visual_light">
          <geom material="op3_light"/>
        </default>
      </default>
      <default class="collision">
        <geom group="3" contype="1" conaffinity="1" condim="3" friction="0.9 0.005 0.0001" rgba="0.8 0.3 0.3 0.4"/>
        <default class="foot">
          <!-- decided: foot box 0.127 x 0.078 x 0.010, sole 0.0305 below the ankle-roll axis,
               centred 0.024 in front of the ankle and 0.010 outward (so the feet do not overlap at y = 0) -->
          <geom type="box" size="0.0635 0.039 0.005" condim="4" friction="1.0 0.01 0.0001"/>
        </default>
      </default>
    </default>
  </default>

  <asset>
    <material name="op3_dark" rgba="0.22 0.22 0.24 1"/>
    <material name="op3_light" rgba="0.85 0.85 0.82 1"/>
  </asset>

  <worldbody>
    <!-- torso: 1.349 kg box, 0.090 x 0.090 x 0.125, bottom at z = 0 of the torso frame (decided) -->
    <!-- base at the zero-pose height 0.0285 + 0.11015 + 0.110 + 0.0305: qpos0 stands straight-legged on z = 0 -->
    <body name="body_link" childclass="op3" pos="0 0 0.27915">
      <freejoint name="root"/>
      <geom class="visual_light" type="box" pos="-0.01 0 0.0625" size="0.045 0.045 0.0625"/>
      <geom name="body_collision" class="collision" type="box" pos="-0.01 0 0.0625" size="0.045 0.045 0.0625"
        mass="1.349"/>
      <site name="com_ref" pos="-0.01 0 0.0625"/>
      <site name="pelvis" pos="0 0 -0.0285"/>
      <!-- seat: centre of the torso's bottom face, z axis = outward normal (down) -->
      <site name="seat" pos="-0.01 0 0" zaxis="0 0 -1"/>

      <!-- head: pan axis at the top of the torso, tilt 0.0285 above it (decided) -->
      <body name="head_pan_link" pos="-0.001 0 0.1365">
        <joint name="head_pan" axis="0 0 1" range="-1.35 1.35"/>
        <geom class="visual" type="cylinder" size="0.012 0.0115" mass="0.012"/>
        <body name="head_tilt_link" pos="0.01 0 0.0285">
          <joint name="head_tilt" axis="0 1 0" range="-1.0 0.82"/>
          <geom class="visual_light" type="box" pos="0 0 0.03" size="0.04 0.045 0.04"/>
          <geom name="head_collision" class="collision" type="box" pos="0 0 0.03" size="0.04 0.045 0.04"
            mass="0.136"/>
          <site name="head" pos="0 0 0.03"/>
          <camera name="egocentric" pos="0.041 0 0.04" xyaxes="0 -1 0 0 0 1" fovy="43.3"/>
        </body>
      </body>

      <!-- left arm -->
      <body name="l_sho_pitch_link" pos="-0.001 0.06 0.111">
        <joint name="l_sho_pitch" axis="0 1 0" range="-3.09 1.0"/>
        <geom class="visual" type="cylinder" size="0.012 0.01" zaxis="0 1 0" pos="0 0.015 0" mass="0.012"/>
        <body name="l_sho_roll_link" pos="0 0.0285 0">
          <joint name="l_sho_roll" axis="1 0 0" range="-2.04 1.52"/>
          <geom class="visual" type="capsule" fromto="0 0.01 0 0 0.08 0" size="0.02"/>
          <geom name="l_sho_roll_collision" class="collision" type="capsule" fromto="0 0.01 0 0 0.08 0"
            size="0.02" mass="0.178"/>
          <body name="l_el_link" pos="0 0.0904 0">
            <joint name="l_el" axis="1 0 0" range="-2.48 0.12"/>
            <geom class="visual_light" type="capsule" fromto="0 0.02 0 0 0.118 0" size="0.012"/>
            <geom name="l_el_collision" class="collision" type="capsule" fromto="0 0.02 0 0 0.118 0"
              size="0.012" mass="0.041"/>
            <site name="l_hand" pos="0 0.13 0"/>
          </body>
        </body>
      </body>

      <!-- right arm (mirror of the left in y; same axes) -->
      <body name="r_sho_pitch_link" pos="-0.001 -0.06 0.111">
        <joint name="r_sho_pitch" axis="0 1 0" range="-3.09 1.0"/>
        <geom class="visual" type="cylinder" size="0.012 0.01" zaxis="0 1 0" pos="0 -0.015 0" mass="0.012"/>
        <body name="r_sho_roll_link" pos="0 -0.0285 0">
          <joint name="r_sho_roll" axis="1 0 0" range="-1.52 2.04"/>
          <geom class="visual" type="capsule" fromto="0 -0.01 0 0 -0.08 0" size="0.02"/>
          <geom name="r_sho_roll_collision" class="collision" type="capsule" fromto="0 -0.01 0 0 -0.08 0"
            size="0.02" mass="0.178"/>
          <body name="r_el_link" pos="0 -0.0904 0">
            <joint name="r_el" axis="1 0 0" range="-0.12 2.48"/>
            <geom class="visual_light" type="capsule" fromto="0 -0.02 0 0 -0.118 0" size="0.012"/>
            <geom name="r_el_collision" class="collision" type="capsule" fromto="0 -0.02 0 0 -0.118 0"
              size="0.012" mass="0.041"/>
            <site name="r_hand" pos="0 -0.13 0"/>
          </body>
        </body>
      </body>

      <!-- left leg: hip yaw, roll and pitch axes intersect 0.0285 below the torso origin at y = +0.035 -->
      <body name="l_hip_yaw_link" pos="0 0.035 -0.0285">
        <joint name="l_hip_yaw" axis="0 0 1" range="-0.74 0.74"/>
        <geom class="visual" type="cylinder" size="0.012 0.004" pos="0 0 0.012" mass="0.012"/>
        <body name="l_hip_roll_link">
          <joint name="l_hip_roll" axis="1 0 0" range="-0.47 0.74"/>
          <geom class="visual" type="box" size="0.03 0.018 0.018"/>
          <geom name="l_hip_roll_collision" class="collision" type="box" size="0.03 0.018 0.018" mass="0.179"/>
          <body name="l_hip_pitch_link">
            <joint name="l_hip_pitch" axis="0 1 0" range="-1.73 0.47"/>
            <geom class="visual_light" type="capsule" fromto="0 0 -0.025 0 0 -0.088" size="0.021"/>
            <geom name="l_thigh_collision" class="collision" type="capsule" fromto="0 0 -0.025 0 0 -0.088"
              size="0.021" mass="0.115"/>
            <body name="l_knee_link" pos="0 0 -0.11015">
              <joint name="l_knee" axis="0 1 0" range="-0.04 2.45"/>
              <geom class="visual_light" type="capsule" fromto="0 0 -0.02 0 0 -0.085" size="0.019"/>
              <geom name="l_shin_collision" class="collision" type="capsule" fromto="0 0 -0.02 0 0 -0.085"
                size="0.019" mass="0.040"/>
              <body name="l_ank_pitch_link" pos="0 0 -0.110">
                <joint name="l_ank_pitch" axis="0 1 0" range="-0.74 0.82"/>
                <geom class="visual" type="box" size="0.03 0.018 0.018"/>
                <geom name="l_ank_pitch_collision" class="collision" type="box" size="0.03 0.018 0.018"
                  mass="0.179"/>
                <body name="l_ank_roll_link">
                  <joint name="l_ank_roll" axis="1 0 0" range="-0.47 0.3"/>
                  <geom class="visual_light" type="box" pos="0.024 0.010 -0.0255" size="0.0635 0.039 0.005"/>
                  <geom name="l_foot_collision" class="foot" pos="0.024 0.010 -0.0255" mass="0.069"/>
                  <site name="l_sole" pos="0.024 0.010 -0.0305"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- right leg (mirror of the left in y; same axes) -->
      <body name="r_hip_yaw_link" pos="0 -0.035 -0.0285">
        <joint name="r_hip_yaw" axis="0 0 1" range="-0.74 0.74"/>
        <geom class="visual" type="cylinder" size="0.012 0.004" pos="0 0 0.012" mass="0.012"/>
        <body name="r_hip_roll_link">
          <joint name="r_hip_roll" axis="1 0 0" range="-0.74 0.47"/>
          <geom class="visual" type="box" size="0.03 0.018 0.018"/>
          <geom name="r_hip_roll_collision" class="collision" type="box" size="0.03 0.018 0.018" mass="0.179"/>
          <body name="r_hip_pitch_link">
            <joint name="r_hip_pitch" axis="0 1 0" range="-1.73 0.47"/>
            <geom class="visual_light" type="capsule" fromto="0 0 -0.025 0 0 -0.088" size="0.021"/>
            <geom name="r_thigh_collision" class="collision" type="capsule" fromto="0 0 -0.025 0 0 -0.088"
              size="0.021" mass="0.115"/>
            <body name="r_knee_link" pos="0 0 -0.11015">
              <joint name="r_knee" axis="0 1 0" range="-0.04 2.45"/>
              <geom class="visual_light" type="capsule" fromto="0 0 -0.02 0 0 -0.085" size="0.019"/>
              <geom name="r_shin_collision" class="collision" type="capsule" fromto="0 0 -0.02 0 0 -0.085"
                size="0.019" mass="0.040"/>
              <body name="r_ank_pitch_link" pos="0 0 -0.110">
                <joint name="r_ank_pitch" axis="0 1 0" range="-0.74 0.82"/>
                <geom class="visual" type="box" size="0.03 0.018 0.018"/>
                <geom name="r_ank_pitch_collision" class="collision" type="box" size="0.03 0.018 0.018"
                  mass="0.179"/>
                <body name="r_ank_roll_link">
                  <joint name="r_ank_roll" axis="1 0 0" range="-0.3 0.47"/>
                  <geom class="visual_light" type="box" pos="0.024 -0.010 -0.0255" size="0.0635 0.039 0.005"/>
                  <geom name="r_foot_collision" class="foot" pos="0.024 -0.010 -0.0255" mass="0.069"/>
                  <site name="r_sole" pos="0.024 -0.010 -0.0305"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- The hip yaw bracket wraps the hip pitch servo on the real robot (a fact of the public model); here the
         bracket has no collision geom, the exclusion is kept so a finer bracket geom cannot create phantom
         contacts. Parent/child pairs are filtered by MuJoCo itself. -->
    <exclude body1="l_hip_yaw_link" body2="l_hip_pitch_link"/>
    <exclude body1="r_hip_yaw_link" body2="r_hip_pitch_link"/>
  </contact>

  <actuator>
    <position class="op3" name="head_pan" joint="head_pan"/>
    <position class="op3" name="head_tilt" joint="head_tilt"/>
    <position class="op3" name="l_sho_pitch" joint="l_sho_pitch"/>
    <position class="op3" name="l_sho_roll" joint="l_sho_roll"/>
    <position class="op3" name="l_el" joint="l_el"/>
    <position class="op3" name="r_sho_pitch" joint="r_sho_pitch"/>
    <position class="op3" name="r_sho_roll" joint="r_sho_roll"/>
    <position class="op3" name="r_el" joint="r_el"/>
    <position class="op3" name="l_hip_yaw" joint="l_hip_yaw"/>
    <position class="op3" name="l_hip_roll" joint="l_hip_roll"/>
    <position class="op3" name="l_hip_pitch" joint="l_hip_pitch"/>
    <position class="op3" name="l_knee" joint="l_knee"/>
    <position class="op3" name="l_ank_pitch" joint="l_ank_pitch"/>
    <position class="op3" name="l_ank_roll" joint="l_ank_roll"/>
    <position class="op3" name="r_hip_yaw" joint="r_hip_yaw"/>
    <position class="op3" name="r_hip_roll" joint="r_hip_roll"/>
    <position class="op3" name="r_hip_pitch" joint="r_hip_pitch"/>
    <position class="op3" name="r_knee" joint="r_knee"/>
    <position class="op3" name="r_ank_pitch" joint="r_ank_pitch"/>
    <position class="op3" name="r_ank_roll" joint="r_ank_roll"/>
  </actuator>

  <keyframe>
    <!-- stand (decided): walking-ready crouch, hip_pitch -0.3, knee 0.8, ank_pitch -0.5: torso upright
         (hip + knee + ankle pitch = 0, so the feet are flat), hips 0.020 in front of the ankles so the centre of
         mass sits over the middle of the feet (0.015 in front of the ankle axis); arms down (sho_roll -/+1.3),
         0.3 forward (sho_pitch -0.3), elbows bent 0.3 towards the body.
         Base height 0.0285 + 0.11015 cos(0.3) + 0.110 cos(0.5) + 0.0305 puts both soles on z = 0. -->
    <key name="stand"
      qpos="0 0 0.26076439608512647 1 0 0 0
            0 0
            -0.3 -1.3 -0.3
            -0.3 1.3 0.3
            0 0 -0.3 0.8 -0.5 0
            0 0 -0.3 0.8 -0.5 0"
      ctrl="0 0
            -0.3 -1.3 -0.3
            -0.3 1.3 0.3
            0 0 -0.3 0.8 -0.5 0
            0 0 -0.3 0.8 -0.5 0"/>
  </keyframe>
</mujoco>
