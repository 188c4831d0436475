<!-- Figure 3: the same sphere arriving from the right on an inclined slide; with anisotropy the bulge is higher and shorter in front of the sphere than behind -->
<mujoco model="block_right">
  <option timestep="0.004"/>
  <visual><headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.3 0.4 0.5"
             width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="2 2 0.05" pos="0 0 -0.04" material="grid"/>
    <body name="block" pos="0 0 0"/>
    <body name="ball" pos="0.13 0.0 0.3">
      <joint name="ball_slide" type="slide" axis="-0.7071 0 -0.7071" damping="0.5"/>
      <geom name="ball" type="sphere" size="0.05" mass="0.5" rgba="0.8 0.3 0.3 1"/>
    </body>
  </worldbody>
</mujoco>
