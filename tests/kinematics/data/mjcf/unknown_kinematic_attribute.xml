<mujoco model="unknown_attribute">
  <option ls_iterations="5"/>
  <worldbody>
    <body name="a">
      <freejoint/>
      <geom type="sphere" size="0.1" frobnicate="1"/>
    </body>
  </worldbody>
</mujoco>
