<!-- Uses attributes MuJoCo 2.2.2 does not know (as the Menagerie's T1, Spot and G1 do); the
     rewrite must make it load, reporting one line per kind of change. -->
<mujoco model="newer_mujoco">
  <compiler angle="radian"/>
  <option integrator="implicitfast" ls_iterations="20">
    <flag eulerdamp="disable"/>
  </option>
  <visual>
    <global ellipsoidinertia="true"/>
  </visual>
  <default>
    <default class="robot">
      <joint actuatorfrcrange="-10 10" damping="0.1"/>
      <position kp="50" kv="2" inheritrange="1"/>
      <general dampratio="1"/>
    </default>
  </default>
  <worldbody>
    <body name="torso" pos="0 0 1" childclass="robot">
      <freejoint/>
      <geom type="box" size="0.1 0.1 0.1"/>
      <body name="arm" pos="0.1 0 0">
        <joint name="shoulder" axis="0 1 0" range="-1 1" actuatorfrcrange="-5 5"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
        <body name="forearm" pos="0.3 0 0">
          <joint name="elbow" axis="0 1 0" range="0 2"/>
          <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position class="robot" name="shoulder" joint="shoulder"/>
    <position class="robot" name="elbow" joint="elbow" kv="3"/>
  </actuator>
  <keyframe>
    <key name="home" qpos="
      0 0 1 1 0 0 0
      0.5 1.0
      " ctrl=" 0.5 1.0 "/>
  </keyframe>
</mujoco>
