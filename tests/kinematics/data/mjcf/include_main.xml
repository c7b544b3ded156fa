<mujoco model="include_main">
  <include file="parts/include_part.xml"/>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
  </worldbody>
</mujoco>
