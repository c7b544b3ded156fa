<mujoco model="include_bad_part">
  <compiler angle="radian" autolimits="true"/>
  <worldbody>
    <body name="pendulum" pos="0 0 1">
      <joint name="swing" type="hinge" axis="0 1 0" range="-1 1"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.5" size="0.02" frobnicate="1"/>
    </body>
  </worldbody>
</mujoco>
