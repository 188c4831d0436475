<!-- A soft ball dropped onto a floor. The layer description is ball.toml: the sphere site
     "flesh_ball" is a point skeleton of thickness 0.1 m; the floor is an obstacle handled by
     flesh, so MuJoCo's own ball-floor contact is switched off at load time. -->
<mujoco model="ball">
  <option timestep="0.002" integrator="implicitfast"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.3 0.4 0.5"
             width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="grid"/>
    <body name="ball" pos="0 0 0.3">
      <freejoint name="ball_free"/>
      <geom name="ball_geom" type="sphere" size="0.1" mass="1.0" rgba="0.9 0.4 0.3 0.3"/>
      <site name="flesh_ball" type="sphere" size="0.1"/>
    </body>
  </worldbody>
</mujoco>
