<mujoco model="rejected">
  <worldbody>
    <body name="a">
      <geom type="sphere" size="0.1"/>
      <joint name="bad" type="hinj"/>
    </body>
  </worldbody>
</mujoco>
