<!-- meshdir resolved relative to this file; one mesh present (meshes/cube.obj), two missing:
     their geoms are removed (one names its mesh, one inherits it from its class), and "ghost"
     (left with no geom) gets a tiny inertial. -->
<mujoco model="mesh_and_missing">
  <compiler angle="radian" meshdir="meshes"/>
  <asset>
    <mesh file="cube.obj"/>
    <mesh name="gone" file="not_here.stl"/>
    <mesh file="also_gone.obj"/>
  </asset>
  <default>
    <default class="visual">
      <geom type="mesh" contype="0" conaffinity="0"/>
    </default>
    <default class="ghost_visual">
      <geom type="mesh" mesh="also_gone" contype="0" conaffinity="0"/>
    </default>
  </default>
  <worldbody>
    <body name="box" pos="0 0 1">
      <freejoint/>
      <geom name="cube" type="mesh" mesh="cube"/>
      <geom class="visual" mesh="gone"/>
      <body name="ghost" pos="0 0 -0.5">
        <joint name="j" type="hinge" axis="0 1 0" limited="true" range="-1 1"/>
        <geom class="ghost_visual"/>
      </body>
    </body>
  </worldbody>
</mujoco>
