<mujoco model="cycle_a">
  <include file="include_cycle_b.xml"/>
</mujoco>
