<!-- Benchmark baseline for figure 3: the same sphere dropped into a MuJoCo flexcomp 3D soft
     body of 8x8x8 nodes (0.24 m cube, bottom layer pinned), MuJoCo's own soft-body model. -->
<mujoco model="block_flex">
  <option timestep="0.0005" integrator="Euler"/>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="2 2 0.05" pos="0 0 -0.04"/>
    <flexcomp name="block" type="grid" count="8 8 8" spacing="0.034 0.034 0.02" pos="0 0 0.04"
              radius="0.004" dim="3" mass="2" rgba="0.8 0.7 0.5 1">
      <elasticity young="2e4" poisson="0.2" damping="0.002"/>
      <edge equality="false"/>
      <contact selfcollide="none" solref="0.01 1"/>
      <pin gridrange="0 0 0 7 7 0"/>
    </flexcomp>
    <body name="ball" pos="0 0 0.3">
      <joint name="ball_slide" type="slide" axis="0 0 1" damping="0.5"/>
      <geom name="ball" type="sphere" size="0.05" mass="0.5" rgba="0.8 0.3 0.3 1"/>
    </body>
  </worldbody>
</mujoco>
