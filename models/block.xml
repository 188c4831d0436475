<!-- Figure 3: a rigid sphere on a vertical slide dropped into a deformable block (108 point skeletons fixed on one static body); the sphere is a flesh obstacle and the bulge around the dent is symmetric -->
<mujoco model="block">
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
    <body name="ball" pos="0.0 0.0 0.3">
      <joint name="ball_slide" type="slide" axis="0 0 1" damping="0.5"/>
      <geom name="ball" type="sphere" size="0.05" mass="0.5" rgba="0.8 0.3 0.3 1"/>
    </body>
  </worldbody>
</mujoco>
