<mujoco model="include_bad_main">
  <include file="parts/include_bad_part.xml"/>
</mujoco>
