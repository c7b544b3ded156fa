<mujoco model="cycle_b">
  <include file="include_cycle_a.xml"/>
</mujoco>
