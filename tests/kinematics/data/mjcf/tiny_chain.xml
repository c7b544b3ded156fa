<!-- A tiny hand-checkable chain for the forward-kinematics test (test_mjcf.cpp computes the
     same positions by hand): free root -> hinge z -> hinge y -> ball -> slide x -> site. -->
<mujoco model="tiny_chain">
  <compiler angle="radian" autolimits="true"/>
  <worldbody>
    <body name="base" pos="0.1 0.2 0.3">
      <freejoint name="root"/>
      <geom type="box" size="0.05 0.05 0.05"/>
      <body name="link1" pos="0.5 0 0">
        <joint name="yaw" type="hinge" axis="0 0 1" range="-1.5 1.5"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.02"/>
        <body name="link2" pos="0.4 0 0">
          <joint name="pitch" type="hinge" axis="0 1 0" range="-2 0.5"/>
          <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02"/>
          <body name="link3" pos="0.3 0 0">
            <joint name="wrist" type="ball" range="0 1.2"/>
            <geom type="sphere" size="0.02"/>
            <body name="slider" pos="0 0 0.2">
              <joint name="extend" type="slide" axis="1 0 0" range="-0.1 0.25"/>
              <geom type="sphere" size="0.03"/>
              <site name="tip" pos="0.1 0 0"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
