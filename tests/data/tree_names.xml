<!-- MjcfTree naming corner cases: unnamed bodies, joints and geoms, a two-joint chain, a
     collision-only (group 3) geom, a mocap body -->
<mujoco>
  <worldbody>
    <geom type="plane" size="1 1 0.1"/>
    <body pos="0 0 1" quat="0.9238795 0 0.3826834 0"><freejoint/>
      <geom type="sphere" size="0.1"/>
      <geom type="box" size="0.1 0.1 0.1" group="3"/>
      <geom name="hit" type="sphere" size="0.1" group="3"/>
      <body name="c" pos="0 0.1 -0.3"><joint type="hinge" axis="1 0 0"/><joint name="s" type="slide"/>
        <geom type="capsule" size="0.05 0.1" pos="0 0 -0.1" euler="30 0 0"/>
        <geom name="n" type="ellipsoid" size="0.1 0.05 0.04"/>
      </body>
    </body>
    <body mocap="true" name="mc" pos="1 0 0"><geom type="box" size=".1 .1 .1"/></body>
  </worldbody>
</mujoco>
