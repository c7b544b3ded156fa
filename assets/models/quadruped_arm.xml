<!--
  moreflow's own quadruped with a manipulator arm (the embedded default for the `spot`-like
  character `quadruped-arm`). Written for this repository from scratch, at the size of a Boston
  Dynamics Spot with arm: body 0.84 x 0.2 x 0.16 m, legs 0.32 + 0.33 m, ~40 kg; a free root,
  12 leg hinges (hip x, hip y, knee per leg), a 6-DoF arm and a 1-DoF gripper (7 arm joints).
  Simple primitive geoms, realistic joint limits, MuJoCo 2.2.2 syntax (no rewrite needed).

  Frame: X forward, Y left, Z up, metres, radians. At qpos0 the legs hang straight with the
  feet on z = 0 and the arm points forward; every joint's zero is inside its range.
  Signs: hip_x about +X (positive = left leg outward), hip_y and knee about +Y (positive hip_y
  swings the foot backward; the knee bends with negative angles so the knees point backward),
  arm pitch joints about +Y (negative shoulder pitch raises the arm), roll joints about the link's
  +X axis, gripper about +Y (negative = open).
-->
<mujoco model="moreflow_quadruped_arm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002"/>

  <default>
    <joint type="hinge" damping="1" armature="0.01"/>
    <geom contype="1" conaffinity="1" condim="3" friction="0.8 0.02 0.01" rgba="0.85 0.7 0.2 1"/>
    <site size="0.01" rgba="1 0.2 0.2 1" group="5"/>
    <position kp="300"/>
    <default class="upper_leg">
      <geom type="capsule" size="0.04" rgba="0.15 0.15 0.15 1"/>
    </default>
    <default class="lower_leg">
      <geom type="capsule" size="0.022" rgba="0.15 0.15 0.15 1"/>
    </default>
    <default class="foot">
      <geom type="sphere" size="0.035" friction="1.0 0.02 0.01" rgba="0.1 0.1 0.1 1"/>
    </default>
  </default>

  <worldbody>
    <body name="body" pos="0 0 0.685">
      <freejoint name="root"/>
      <geom name="body" type="box" size="0.42 0.1 0.08"/>
      <site name="imu" pos="0 0 0"/>

      <body name="front_left_hip" pos="0.30 0.055 0">
        <joint name="front_left_hip_x" axis="1 0 0" range="-0.75 0.75"/>
        <inertial pos="0 0.03 0" mass="1.5" diaginertia="2e-3 2e-3 2e-3"/>
        <body name="front_left_upper_leg" pos="0 0.11 0">
          <joint name="front_left_hip_y" axis="0 1 0" range="-1.0 2.3"/>
          <geom name="front_left_upper_leg" class="upper_leg" fromto="0 0 0 0 0 -0.30"/>
          <body name="front_left_lower_leg" pos="0 0 -0.32">
            <joint name="front_left_knee" axis="0 1 0" range="-2.7 0"/>
            <geom name="front_left_lower_leg" class="lower_leg" fromto="0 0 -0.02 0 0 -0.31"/>
            <body name="front_left_foot" pos="0 0 -0.33">
              <geom name="front_left_foot" class="foot"/>
              <site name="front_left_foot_site" pos="0 0 -0.035"/>
            </body>
          </body>
        </body>
      </body>

      <body name="front_right_hip" pos="0.30 -0.055 0">
        <joint name="front_right_hip_x" axis="1 0 0" range="-0.75 0.75"/>
        <inertial pos="0 -0.03 0" mass="1.5" diaginertia="2e-3 2e-3 2e-3"/>
        <body name="front_right_upper_leg" pos="0 -0.11 0">
          <joint name="front_right_hip_y" axis="0 1 0" range="-1.0 2.3"/>
          <geom name="front_right_upper_leg" class="upper_leg" fromto="0 0 0 0 0 -0.30"/>
          <body name="front_right_lower_leg" pos="0 0 -0.32">
            <joint name="front_right_knee" axis="0 1 0" range="-2.7 0"/>
            <geom name="front_right_lower_leg" class="lower_leg" fromto="0 0 -0.02 0 0 -0.31"/>
            <body name="front_right_foot" pos="0 0 -0.33">
              <geom name="front_right_foot" class="foot"/>
              <site name="front_right_foot_site" pos="0 0 -0.035"/>
            </body>
          </body>
        </body>
      </body>

      <body name="rear_left_hip" pos="-0.30 0.055 0">
        <joint name="rear_left_hip_x" axis="1 0 0" range="-0.75 0.75"/>
        <inertial pos="0 0.03 0" mass="1.5" diaginertia="2e-3 2e-3 2e-3"/>
        <body name="rear_left_upper_leg" pos="0 0.11 0">
          <joint name="rear_left_hip_y" axis="0 1 0" range="-1.0 2.3"/>
          <geom name="rear_left_upper_leg" class="upper_leg" fromto="0 0 0 0 0 -0.30"/>
          <body name="rear_left_lower_leg" pos="0 0 -0.32">
            <joint name="rear_left_knee" axis="0 1 0" range="-2.7 0"/>
            <geom name="rear_left_lower_leg" class="lower_leg" fromto="0 0 -0.02 0 0 -0.31"/>
            <body name="rear_left_foot" pos="0 0 -0.33">
              <geom name="rear_left_foot" class="foot"/>
              <site name="rear_left_foot_site" pos="0 0 -0.035"/>
            </body>
          </body>
        </body>
      </body>

      <body name="rear_right_hip" pos="-0.30 -0.055 0">
        <joint name="rear_right_hip_x" axis="1 0 0" range="-0.75 0.75"/>
        <inertial pos="0 -0.03 0" mass="1.5" diaginertia="2e-3 2e-3 2e-3"/>
        <body name="rear_right_upper_leg" pos="0 -0.11 0">
          <joint name="rear_right_hip_y" axis="0 1 0" range="-1.0 2.3"/>
          <geom name="rear_right_upper_leg" class="upper_leg" fromto="0 0 0 0 0 -0.30"/>
          <body name="rear_right_lower_leg" pos="0 0 -0.32">
            <joint name="rear_right_knee" axis="0 1 0" range="-2.7 0"/>
            <geom name="rear_right_lower_leg" class="lower_leg" fromto="0 0 -0.02 0 0 -0.31"/>
            <body name="rear_right_foot" pos="0 0 -0.33">
              <geom name="rear_right_foot" class="foot"/>
              <site name="rear_right_foot_site" pos="0 0 -0.035"/>
            </body>
          </body>
        </body>
      </body>

      <body name="arm_base" pos="0.27 0 0.08">
        <joint name="arm_shoulder_yaw" axis="0 0 1" range="-2.6 3.1"/>
        <geom name="arm_base" type="cylinder" size="0.045 0.03" pos="0 0 0.03" rgba="0.15 0.15 0.15 1"/>
        <body name="arm_upper" pos="0 0 0.07">
          <joint name="arm_shoulder_pitch" axis="0 1 0" range="-3.1 0.5"/>
          <geom name="arm_upper" type="capsule" fromto="0.03 0 0 0.32 0 0" size="0.035"/>
          <body name="arm_elbow" pos="0.34 0 0">
            <joint name="arm_elbow_pitch" axis="0 1 0" range="0 3.1"/>
            <inertial pos="0 0 0.03" mass="0.5" diaginertia="5e-4 5e-4 5e-4"/>
            <body name="arm_forearm" pos="0 0 0.06">
              <joint name="arm_elbow_roll" axis="1 0 0" range="-2.8 2.8"/>
              <geom name="arm_forearm" type="capsule" fromto="0.04 0 0 0.36 0 0" size="0.03"/>
              <body name="arm_wrist" pos="0.40 0 0">
                <joint name="arm_wrist_pitch" axis="0 1 0" range="-1.8 1.8"/>
                <geom name="arm_wrist" type="sphere" size="0.035" rgba="0.15 0.15 0.15 1"/>
                <body name="arm_hand" pos="0 0 0">
                  <joint name="arm_wrist_roll" axis="1 0 0" range="-2.8 2.8"/>
                  <geom name="arm_hand" type="box" size="0.05 0.03 0.02" pos="0.06 0 -0.005"/>
                  <body name="arm_gripper_jaw" pos="0.09 0 0.015">
                    <joint name="arm_gripper" axis="0 1 0" range="-1.5 0"/>
                    <geom name="arm_gripper_jaw" type="box" size="0.045 0.015 0.006" pos="0.045 0 0"/>
                  </body>
                  <body name="arm_tool" pos="0.15 0 0">
                    <site name="gripper_site" pos="0 0 0"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="body" body2="front_left_upper_leg"/>
    <exclude body1="body" body2="front_right_upper_leg"/>
    <exclude body1="body" body2="rear_left_upper_leg"/>
    <exclude body1="body" body2="rear_right_upper_leg"/>
    <exclude body1="body" body2="arm_upper"/>
    <exclude body1="arm_base" body2="arm_upper"/>
    <exclude body1="arm_upper" body2="arm_forearm"/>
    <exclude body1="arm_forearm" body2="arm_hand"/>
    <exclude body1="arm_wrist" body2="arm_gripper_jaw"/>
  </contact>

  <actuator>
    <position name="front_left_hip_x" joint="front_left_hip_x" ctrlrange="-0.75 0.75"/>
    <position name="front_left_hip_y" joint="front_left_hip_y" ctrlrange="-1.0 2.3"/>
    <position name="front_left_knee" joint="front_left_knee" ctrlrange="-2.7 0"/>
    <position name="front_right_hip_x" joint="front_right_hip_x" ctrlrange="-0.75 0.75"/>
    <position name="front_right_hip_y" joint="front_right_hip_y" ctrlrange="-1.0 2.3"/>
    <position name="front_right_knee" joint="front_right_knee" ctrlrange="-2.7 0"/>
    <position name="rear_left_hip_x" joint="rear_left_hip_x" ctrlrange="-0.75 0.75"/>
    <position name="rear_left_hip_y" joint="rear_left_hip_y" ctrlrange="-1.0 2.3"/>
    <position name="rear_left_knee" joint="rear_left_knee" ctrlrange="-2.7 0"/>
    <position name="rear_right_hip_x" joint="rear_right_hip_x" ctrlrange="-0.75 0.75"/>
    <position name="rear_right_hip_y" joint="rear_right_hip_y" ctrlrange="-1.0 2.3"/>
    <position name="rear_right_knee" joint="rear_right_knee" ctrlrange="-2.7 0"/>
    <position name="arm_shoulder_yaw" joint="arm_shoulder_yaw" ctrlrange="-2.6 3.1" kp="150"/>
    <position name="arm_shoulder_pitch" joint="arm_shoulder_pitch" ctrlrange="-3.1 0.5" kp="150"/>
    <position name="arm_elbow_pitch" joint="arm_elbow_pitch" ctrlrange="0 3.1" kp="150"/>
    <position name="arm_elbow_roll" joint="arm_elbow_roll" ctrlrange="-2.8 2.8" kp="50"/>
    <position name="arm_wrist_pitch" joint="arm_wrist_pitch" ctrlrange="-1.8 1.8" kp="50"/>
    <position name="arm_wrist_roll" joint="arm_wrist_roll" ctrlrange="-2.8 2.8" kp="50"/>
    <position name="arm_gripper" joint="arm_gripper" ctrlrange="-1.5 0" kp="20"/>
  </actuator>

  <keyframe>
    <!-- standing with bent legs, the arm stowed on top of the body -->
    <key name="home" qpos="0 0 0.486 1 0 0 0  0 0.9 -1.6  0 0.9 -1.6  0 0.9 -1.6  0 0.9 -1.6  0 -3.1 3.1 0 0 0 0"/>
  </keyframe>
</mujoco>
