<!--
  moreflow's own small humanoid robot (the embedded default for the `t1`-like character
  `small-humanoid`). Written for this repository from scratch: about 1.2 m tall and ~25 kg,
  with the joint layout of a small humanoid such as the Booster T1: a free root + 23 hinges
  (head 2, waist 1, arms 4 per side, legs 6 per side). Simple primitive geoms, realistic joint
  limits, MuJoCo 2.2.2 syntax (no rewrite needed).

  Frame: X forward, Y left, Z up, metres, radians. At qpos0 the robot stands upright with its
  soles on z = 0, arms hanging, all joints at zero (the zero of every joint is inside its range).
  Sign conventions: pitch joints turn about +Y (negative = limb swings forward for hips/elbows,
  positive knee = flexion), roll about +X (positive = left limb outward), yaw about +Z.
-->
<mujoco model="moreflow_small_humanoid">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002"/>

  <default>
    <joint type="hinge" damping="0.5" armature="0.01" frictionloss="0.05"/>
    <geom contype="1" conaffinity="1" condim="3" friction="0.9 0.02 0.01" rgba="0.55 0.58 0.62 1"/>
    <site size="0.01" rgba="1 0.2 0.2 1" group="5"/>
    <position kp="60"/>
    <default class="link">
      <!-- bodies that only carry a joint (no geom of their own) -->
      <geom contype="0" conaffinity="0"/>
    </default>
  </default>

  <worldbody>
    <body name="pelvis" pos="0 0 0.64">
      <freejoint name="root"/>
      <geom name="pelvis" type="box" size="0.07 0.1 0.045"/>
      <site name="imu" pos="0 0 0"/>

      <body name="torso" pos="0 0 0.06">
        <joint name="waist_yaw" axis="0 0 1" range="-1.57 1.57"/>
        <geom name="torso" type="box" size="0.075 0.105 0.12" pos="0 0 0.16"/>

        <body name="neck" pos="0 0 0.30">
          <joint name="head_yaw" axis="0 0 1" range="-1.4 1.4"/>
          <inertial pos="0 0 0.02" mass="0.3" diaginertia="2e-4 2e-4 2e-4"/>
          <body name="head" pos="0 0 0.04">
            <joint name="head_pitch" axis="0 1 0" range="-0.6 0.9"/>
            <geom name="head" type="sphere" size="0.08" pos="0.01 0 0.08"/>
            <site name="head_site" pos="0.01 0 0.08"/>
          </body>
        </body>

        <body name="left_shoulder_pitch_link" pos="0 0.13 0.25">
          <joint name="left_shoulder_pitch" axis="0 1 0" range="-3.1 1.1"/>
          <inertial pos="0 0.02 0" mass="0.3" diaginertia="2e-4 2e-4 2e-4"/>
          <body name="left_shoulder_roll_link" pos="0 0.04 0">
            <joint name="left_shoulder_roll" axis="1 0 0" range="-0.25 2.9"/>
            <inertial pos="0 0 0" mass="0.2" diaginertia="1e-4 1e-4 1e-4"/>
            <body name="left_upper_arm" pos="0 0 0">
              <joint name="left_shoulder_yaw" axis="0 0 1" range="-1.6 1.6"/>
              <geom name="left_upper_arm" type="capsule" fromto="0 0 -0.02 0 0 -0.17" size="0.03"/>
              <body name="left_forearm" pos="0 0 -0.19">
                <joint name="left_elbow" axis="0 1 0" range="-2.3 0"/>
                <geom name="left_forearm" type="capsule" fromto="0 0 -0.02 0 0 -0.16" size="0.025"/>
                <body name="left_hand" pos="0 0 -0.18">
                  <geom name="left_hand" type="sphere" size="0.03" pos="0 0 -0.02"/>
                  <site name="left_hand_site" pos="0 0 -0.03"/>
                </body>
              </body>
            </body>
          </body>
        </body>

        <body name="right_shoulder_pitch_link" pos="0 -0.13 0.25">
          <joint name="right_shoulder_pitch" axis="0 1 0" range="-3.1 1.1"/>
          <inertial pos="0 -0.02 0" mass="0.3" diaginertia="2e-4 2e-4 2e-4"/>
          <body name="right_shoulder_roll_link" pos="0 -0.04 0">
            <joint name="right_shoulder_roll" axis="1 0 0" range="-2.9 0.25"/>
            <inertial pos="0 0 0" mass="0.2" diaginertia="1e-4 1e-4 1e-4"/>
            <body name="right_upper_arm" pos="0 0 0">
              <joint name="right_shoulder_yaw" axis="0 0 1" range="-1.6 1.6"/>
              <geom name="right_upper_arm" type="capsule" fromto="0 0 -0.02 0 0 -0.17" size="0.03"/>
              <body name="right_forearm" pos="0 0 -0.19">
                <joint name="right_elbow" axis="0 1 0" range="-2.3 0"/>
                <geom name="right_forearm" type="capsule" fromto="0 0 -0.02 0 0 -0.16" size="0.025"/>
                <body name="right_hand" pos="0 0 -0.18">
                  <geom name="right_hand" type="sphere" size="0.03" pos="0 0 -0.02"/>
                  <site name="right_hand_site" pos="0 0 -0.03"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <body name="left_hip_pitch_link" pos="0 0.09 -0.05">
        <joint name="left_hip_pitch" axis="0 1 0" range="-2.0 0.8"/>
        <inertial pos="0 0 0" mass="0.5" diaginertia="3e-4 3e-4 3e-4"/>
        <body name="left_hip_roll_link" pos="0 0 0">
          <joint name="left_hip_roll" axis="1 0 0" range="-0.35 1.5"/>
          <inertial pos="0 0 -0.01" mass="0.4" diaginertia="3e-4 3e-4 3e-4"/>
          <body name="left_thigh" pos="0 0 -0.02">
            <joint name="left_hip_yaw" axis="0 0 1" range="-1.0 1.0"/>
            <geom name="left_thigh" type="capsule" fromto="0 0 -0.03 0 0 -0.24" size="0.045"/>
            <body name="left_shank" pos="0 0 -0.26">
              <joint name="left_knee" axis="0 1 0" range="0 2.4"/>
              <geom name="left_shank" type="capsule" fromto="0 0 -0.03 0 0 -0.23" size="0.04"/>
              <body name="left_ankle_pitch_link" pos="0 0 -0.26">
                <joint name="left_ankle_pitch" axis="0 1 0" range="-0.9 0.6"/>
                <inertial pos="0 0 0" mass="0.1" diaginertia="5e-5 5e-5 5e-5"/>
                <body name="left_foot" pos="0 0 0">
                  <joint name="left_ankle_roll" axis="1 0 0" range="-0.4 0.4"/>
                  <geom name="left_foot" type="box" size="0.09 0.04 0.015" pos="0.02 0 -0.035"/>
                  <site name="left_foot_site" pos="0.02 0 -0.05"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <body name="right_hip_pitch_link" pos="0 -0.09 -0.05">
        <joint name="right_hip_pitch" axis="0 1 0" range="-2.0 0.8"/>
        <inertial pos="0 0 0" mass="0.5" diaginertia="3e-4 3e-4 3e-4"/>
        <body name="right_hip_roll_link" pos="0 0 0">
          <joint name="right_hip_roll" axis="1 0 0" range="-1.5 0.35"/>
          <inertial pos="0 0 -0.01" mass="0.4" diaginertia="3e-4 3e-4 3e-4"/>
          <body name="right_thigh" pos="0 0 -0.02">
            <joint name="right_hip_yaw" axis="0 0 1" range="-1.0 1.0"/>
            <geom name="right_thigh" type="capsule" fromto="0 0 -0.03 0 0 -0.24" size="0.045"/>
            <body name="right_shank" pos="0 0 -0.26">
              <joint name="right_knee" axis="0 1 0" range="0 2.4"/>
              <geom name="right_shank" type="capsule" fromto="0 0 -0.03 0 0 -0.23" size="0.04"/>
              <body name="right_ankle_pitch_link" pos="0 0 -0.26">
                <joint name="right_ankle_pitch" axis="0 1 0" range="-0.9 0.6"/>
                <inertial pos="0 0 0" mass="0.1" diaginertia="5e-5 5e-5 5e-5"/>
                <body name="right_foot" pos="0 0 0">
                  <joint name="right_ankle_roll" axis="1 0 0" range="-0.4 0.4"/>
                  <geom name="right_foot" type="box" size="0.09 0.04 0.015" pos="0.02 0 -0.035"/>
                  <site name="right_foot_site" pos="0.02 0 -0.05"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- neighbours two links apart that touch at the joint -->
    <exclude body1="pelvis" body2="left_thigh"/>
    <exclude body1="pelvis" body2="right_thigh"/>
    <exclude body1="torso" body2="head"/>
    <exclude body1="torso" body2="left_upper_arm"/>
    <exclude body1="torso" body2="right_upper_arm"/>
    <exclude body1="left_shank" body2="left_foot"/>
    <exclude body1="right_shank" body2="right_foot"/>
  </contact>

  <actuator>
    <position name="waist_yaw" joint="waist_yaw" ctrlrange="-1.57 1.57" kp="120"/>
    <position name="head_yaw" joint="head_yaw" ctrlrange="-1.4 1.4" kp="10"/>
    <position name="head_pitch" joint="head_pitch" ctrlrange="-0.6 0.9" kp="10"/>
    <position name="left_shoulder_pitch" joint="left_shoulder_pitch" ctrlrange="-3.1 1.1"/>
    <position name="left_shoulder_roll" joint="left_shoulder_roll" ctrlrange="-0.25 2.9"/>
    <position name="left_shoulder_yaw" joint="left_shoulder_yaw" ctrlrange="-1.6 1.6"/>
    <position name="left_elbow" joint="left_elbow" ctrlrange="-2.3 0"/>
    <position name="right_shoulder_pitch" joint="right_shoulder_pitch" ctrlrange="-3.1 1.1"/>
    <position name="right_shoulder_roll" joint="right_shoulder_roll" ctrlrange="-2.9 0.25"/>
    <position name="right_shoulder_yaw" joint="right_shoulder_yaw" ctrlrange="-1.6 1.6"/>
    <position name="right_elbow" joint="right_elbow" ctrlrange="-2.3 0"/>
    <position name="left_hip_pitch" joint="left_hip_pitch" ctrlrange="-2.0 0.8" kp="150"/>
    <position name="left_hip_roll" joint="left_hip_roll" ctrlrange="-0.35 1.5" kp="150"/>
    <position name="left_hip_yaw" joint="left_hip_yaw" ctrlrange="-1.0 1.0" kp="100"/>
    <position name="left_knee" joint="left_knee" ctrlrange="0 2.4" kp="200"/>
    <position name="left_ankle_pitch" joint="left_ankle_pitch" ctrlrange="-0.9 0.6" kp="80"/>
    <position name="left_ankle_roll" joint="left_ankle_roll" ctrlrange="-0.4 0.4" kp="40"/>
    <position name="right_hip_pitch" joint="right_hip_pitch" ctrlrange="-2.0 0.8" kp="150"/>
    <position name="right_hip_roll" joint="right_hip_roll" ctrlrange="-1.5 0.35" kp="150"/>
    <position name="right_hip_yaw" joint="right_hip_yaw" ctrlrange="-1.0 1.0" kp="100"/>
    <position name="right_knee" joint="right_knee" ctrlrange="0 2.4" kp="200"/>
    <position name="right_ankle_pitch" joint="right_ankle_pitch" ctrlrange="-0.9 0.6" kp="80"/>
    <position name="right_ankle_roll" joint="right_ankle_roll" ctrlrange="-0.4 0.4" kp="40"/>
  </actuator>

  <keyframe>
    <!-- a relaxed stance: knees bent 0.6 rad, feet flat, elbows bent -->
    <key name="home" qpos="0 0 0.617 1 0 0 0  0  0 0  0 0.15 0 -0.4  0 -0.15 0 -0.4  -0.3 0 0 0.6 -0.3 0  -0.3 0 0 0.6 -0.3 0"/>
  </keyframe>
</mujoco>
