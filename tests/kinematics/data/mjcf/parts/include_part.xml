<mujoco model="include_part">
  <compiler angle="radian" autolimits="true"/>
  <worldbody>
    <body name="pendulum" pos="0 0 1">
      <joint name="swing" type="hinge" axis="0 1 0" range="-1 1"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.5" size="0.02"/>
    </body>
  </worldbody>
</mujoco>
