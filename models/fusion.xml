<!-- Figure 8: two blocks of soft substance (64 particles each, point skeletons on slide-jointed bodies) pressed together progressively by two plates in zero gravity: they first collide, then fuse once the compression force across their contact surface exceeds the substance's fusion threshold. Plates are flesh obstacles -->
<mujoco model="fusion">
  <option timestep="0.002" gravity="0 0 0"/>
  <visual><headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.3 0.4 0.5"
             width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>
  <default>
    <default class="particle">
      <joint type="slide" damping="0.0" armature="0"/>
      <geom type="sphere" size="0.012" mass="0.01" rgba="0.9 0.8 0.5 0.2" friction="0.8"/>
      <site type="sphere" size="0.03"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="grid"/>
    <body name="a0_0_0" pos="-0.15500 -0.04500 0.25500" childclass="particle">
      <joint name="a0_0_0_x" axis="1 0 0"/><joint name="a0_0_0_y" axis="0 1 0"/><joint name="a0_0_0_z" axis="0 0 1"/>
      <geom name="a0_0_0_g"/><site name="flesh_a0_0_0"/>
    </body>
    <body name="a0_0_1" pos="-0.15500 -0.04500 0.28500" childclass="particle">
      <joint name="a0_0_1_x" axis="1 0 0"/><joint name="a0_0_1_y" axis="0 1 0"/><joint name="a0_0_1_z" axis="0 0 1"/>
      <geom name="a0_0_1_g"/><site name="flesh_a0_0_1"/>
    </body>
    <body name="a0_0_2" pos="-0.15500 -0.04500 0.31500" childclass="particle">
      <joint name="a0_0_2_x" axis="1 0 0"/><joint name="a0_0_2_y" axis="0 1 0"/><joint name="a0_0_2_z" axis="0 0 1"/>
      <geom name="a0_0_2_g"/><site name="flesh_a0_0_2"/>
    </body>
    <body name="a0_0_3" pos="-0.15500 -0.04500 0.34500" childclass="particle">
      <joint name="a0_0_3_x" axis="1 0 0"/><joint name="a0_0_3_y" axis="0 1 0"/><joint name="a0_0_3_z" axis="0 0 1"/>
      <geom name="a0_0_3_g"/><site name="flesh_a0_0_3"/>
    </body>
    <body name="a0_1_0" pos="-0.15500 -0.01500 0.25500" childclass="particle">
      <joint name="a0_1_0_x" axis="1 0 0"/><joint name="a0_1_0_y" axis="0 1 0"/><joint name="a0_1_0_z" axis="0 0 1"/>
      <geom name="a0_1_0_g"/><site name="flesh_a0_1_0"/>
    </body>
    <body name="a0_1_1" pos="-0.15500 -0.01500 0.28500" childclass="particle">
      <joint name="a0_1_1_x" axis="1 0 0"/><joint name="a0_1_1_y" axis="0 1 0"/><joint name="a0_1_1_z" axis="0 0 1"/>
      <geom name="a0_1_1_g"/><site name="flesh_a0_1_1"/>
    </body>
    <body name="a0_1_2" pos="-0.15500 -0.01500 0.31500" childclass="particle">
      <joint name="a0_1_2_x" axis="1 0 0"/><joint name="a0_1_2_y" axis="0 1 0"/><joint name="a0_1_2_z" axis="0 0 1"/>
      <geom name="a0_1_2_g"/><site name="flesh_a0_1_2"/>
    </body>
    <body name="a0_1_3" pos="-0.15500 -0.01500 0.34500" childclass="particle">
      <joint name="a0_1_3_x" axis="1 0 0"/><joint name="a0_1_3_y" axis="0 1 0"/><joint name="a0_1_3_z" axis="0 0 1"/>
      <geom name="a0_1_3_g"/><site name="flesh_a0_1_3"/>
    </body>
    <body name="a0_2_0" pos="-0.15500 0.01500 0.25500" childclass="particle">
      <joint name="a0_2_0_x" axis="1 0 0"/><joint name="a0_2_0_y" axis="0 1 0"/><joint name="a0_2_0_z" axis="0 0 1"/>
      <geom name="a0_2_0_g"/><site name="flesh_a0_2_0"/>
    </body>
    <body name="a0_2_1" pos="-0.15500 0.01500 0.28500" childclass="particle">
      <joint name="a0_2_1_x" axis="1 0 0"/><joint name="a0_2_1_y" axis="0 1 0"/><joint name="a0_2_1_z" axis="0 0 1"/>
      <geom name="a0_2_1_g"/><site name="flesh_a0_2_1"/>
    </body>
    <body name="a0_2_2" pos="-0.15500 0.01500 0.31500" childclass="particle">
      <joint name="a0_2_2_x" axis="1 0 0"/><joint name="a0_2_2_y" axis="0 1 0"/><joint name="a0_2_2_z" axis="0 0 1"/>
      <geom name="a0_2_2_g"/><site name="flesh_a0_2_2"/>
    </body>
    <body name="a0_2_3" pos="-0.15500 0.01500 0.34500" childclass="particle">
      <joint name="a0_2_3_x" axis="1 0 0"/><joint name="a0_2_3_y" axis="0 1 0"/><joint name="a0_2_3_z" axis="0 0 1"/>
      <geom name="a0_2_3_g"/><site name="flesh_a0_2_3"/>
    </body>
    <body name="a0_3_0" pos="-0.15500 0.04500 0.25500" childclass="particle">
      <joint name="a0_3_0_x" axis="1 0 0"/><joint name="a0_3_0_y" axis="0 1 0"/><joint name="a0_3_0_z" axis="0 0 1"/>
      <geom name="a0_3_0_g"/><site name="flesh_a0_3_0"/>
    </body>
    <body name="a0_3_1" pos="-0.15500 0.04500 0.28500" childclass="particle">
      <joint name="a0_3_1_x" axis="1 0 0"/><joint name="a0_3_1_y" axis="0 1 0"/><joint name="a0_3_1_z" axis="0 0 1"/>
      <geom name="a0_3_1_g"/><site name="flesh_a0_3_1"/>
    </body>
    <body name="a0_3_2" pos="-0.15500 0.04500 0.31500" childclass="particle">
      <joint name="a0_3_2_x" axis="1 0 0"/><joint name="a0_3_2_y" axis="0 1 0"/><joint name="a0_3_2_z" axis="0 0 1"/>
      <geom name="a0_3_2_g"/><site name="flesh_a0_3_2"/>
    </body>
    <body name="a0_3_3" pos="-0.15500 0.04500 0.34500" childclass="particle">
      <joint name="a0_3_3_x" axis="1 0 0"/><joint name="a0_3_3_y" axis="0 1 0"/><joint name="a0_3_3_z" axis="0 0 1"/>
      <geom name="a0_3_3_g"/><site name="flesh_a0_3_3"/>
    </body>
    <body name="a1_0_0" pos="-0.12500 -0.04500 0.25500" childclass="particle">
      <joint name="a1_0_0_x" axis="1 0 0"/><joint name="a1_0_0_y" axis="0 1 0"/><joint name="a1_0_0_z" axis="0 0 1"/>
      <geom name="a1_0_0_g"/><site name="flesh_a1_0_0"/>
    </body>
    <body name="a1_0_1" pos="-0.12500 -0.04500 0.28500" childclass="particle">
      <joint name="a1_0_1_x" axis="1 0 0"/><joint name="a1_0_1_y" axis="0 1 0"/><joint name="a1_0_1_z" axis="0 0 1"/>
      <geom name="a1_0_1_g"/><site name="flesh_a1_0_1"/>
    </body>
    <body name="a1_0_2" pos="-0.12500 -0.04500 0.31500" childclass="particle">
      <joint name="a1_0_2_x" axis="1 0 0"/><joint name="a1_0_2_y" axis="0 1 0"/><joint name="a1_0_2_z" axis="0 0 1"/>
      <geom name="a1_0_2_g"/><site name="flesh_a1_0_2"/>
    </body>
    <body name="a1_0_3" pos="-0.12500 -0.04500 0.34500" childclass="particle">
      <joint name="a1_0_3_x" axis="1 0 0"/><joint name="a1_0_3_y" axis="0 1 0"/><joint name="a1_0_3_z" axis="0 0 1"/>
      <geom name="a1_0_3_g"/><site name="flesh_a1_0_3"/>
    </body>
    <body name="a1_1_0" pos="-0.12500 -0.01500 0.25500" childclass="particle">
      <joint name="a1_1_0_x" axis="1 0 0"/><joint name="a1_1_0_y" axis="0 1 0"/><joint name="a1_1_0_z" axis="0 0 1"/>
      <geom name="a1_1_0_g"/><site name="flesh_a1_1_0"/>
    </body>
    <body name="a1_1_1" pos="-0.12500 -0.01500 0.28500" childclass="particle">
      <joint name="a1_1_1_x" axis="1 0 0"/><joint name="a1_1_1_y" axis="0 1 0"/><joint name="a1_1_1_z" axis="0 0 1"/>
      <geom name="a1_1_1_g"/><site name="flesh_a1_1_1"/>
    </body>
    <body name="a1_1_2" pos="-0.12500 -0.01500 0.31500" childclass="particle">
      <joint name="a1_1_2_x" axis="1 0 0"/><joint name="a1_1_2_y" axis="0 1 0"/><joint name="a1_1_2_z" axis="0 0 1"/>
      <geom name="a1_1_2_g"/><site name="flesh_a1_1_2"/>
    </body>
    <body name="a1_1_3" pos="-0.12500 -0.01500 0.34500" childclass="particle">
      <joint name="a1_1_3_x" axis="1 0 0"/><joint name="a1_1_3_y" axis="0 1 0"/><joint name="a1_1_3_z" axis="0 0 1"/>
      <geom name="a1_1_3_g"/><site name="flesh_a1_1_3"/>
    </body>
    <body name="a1_2_0" pos="-0.12500 0.01500 0.25500" childclass="particle">
      <joint name="a1_2_0_x" axis="1 0 0"/><joint name="a1_2_0_y" axis="0 1 0"/><joint name="a1_2_0_z" axis="0 0 1"/>
      <geom name="a1_2_0_g"/><site name="flesh_a1_2_0"/>
    </body>
    <body name="a1_2_1" pos="-0.12500 0.01500 0.28500" childclass="particle">
      <joint name="a1_2_1_x" axis="1 0 0"/><joint name="a1_2_1_y" axis="0 1 0"/><joint name="a1_2_1_z" axis="0 0 1"/>
      <geom name="a1_2_1_g"/><site name="flesh_a1_2_1"/>
    </body>
    <body name="a1_2_2" pos="-0.12500 0.01500 0.31500" childclass="particle">
      <joint name="a1_2_2_x" axis="1 0 0"/><joint name="a1_2_2_y" axis="0 1 0"/><joint name="a1_2_2_z" axis="0 0 1"/>
      <geom name="a1_2_2_g"/><site name="flesh_a1_2_2"/>
    </body>
    <body name="a1_2_3" pos="-0.12500 0.01500 0.34500" childclass="particle">
      <joint name="a1_2_3_x" axis="1 0 0"/><joint name="a1_2_3_y" axis="0 1 0"/><joint name="a1_2_3_z" axis="0 0 1"/>
      <geom name="a1_2_3_g"/><site name="flesh_a1_2_3"/>
    </body>
    <body name="a1_3_0" pos="-0.12500 0.04500 0.25500" childclass="particle">
      <joint name="a1_3_0_x" axis="1 0 0"/><joint name="a1_3_0_y" axis="0 1 0"/><joint name="a1_3_0_z" axis="0 0 1"/>
      <geom name="a1_3_0_g"/><site name="flesh_a1_3_0"/>
    </body>
    <body name="a1_3_1" pos="-0.12500 0.04500 0.28500" childclass="particle">
      <joint name="a1_3_1_x" axis="1 0 0"/><joint name="a1_3_1_y" axis="0 1 0"/><joint name="a1_3_1_z" axis="0 0 1"/>
      <geom name="a1_3_1_g"/><site name="flesh_a1_3_1"/>
    </body>
    <body name="a1_3_2" pos="-0.12500 0.04500 0.31500" childclass="particle">
      <joint name="a1_3_2_x" axis="1 0 0"/><joint name="a1_3_2_y" axis="0 1 0"/><joint name="a1_3_2_z" axis="0 0 1"/>
      <geom name="a1_3_2_g"/><site name="flesh_a1_3_2"/>
    </body>
    <body name="a1_3_3" pos="-0.12500 0.04500 0.34500" childclass="particle">
      <joint name="a1_3_3_x" axis="1 0 0"/><joint name="a1_3_3_y" axis="0 1 0"/><joint name="a1_3_3_z" axis="0 0 1"/>
      <geom name="a1_3_3_g"/><site name="flesh_a1_3_3"/>
    </body>
    <body name="a2_0_0" pos="-0.09500 -0.04500 0.25500" childclass="particle">
      <joint name="a2_0_0_x" axis="1 0 0"/><joint name="a2_0_0_y" axis="0 1 0"/><joint name="a2_0_0_z" axis="0 0 1"/>
      <geom name="a2_0_0_g"/><site name="flesh_a2_0_0"/>
    </body>
    <body name="a2_0_1" pos="-0.09500 -0.04500 0.28500" childclass="particle">
      <joint name="a2_0_1_x" axis="1 0 0"/><joint name="a2_0_1_y" axis="0 1 0"/><joint name="a2_0_1_z" axis="0 0 1"/>
      <geom name="a2_0_1_g"/><site name="flesh_a2_0_1"/>
    </body>
    <body name="a2_0_2" pos="-0.09500 -0.04500 0.31500" childclass="particle">
      <joint name="a2_0_2_x" axis="1 0 0"/><joint name="a2_0_2_y" axis="0 1 0"/><joint name="a2_0_2_z" axis="0 0 1"/>
      <geom name="a2_0_2_g"/><site name="flesh_a2_0_2"/>
    </body>
    <body name="a2_0_3" pos="-0.09500 -0.04500 0.34500" childclass="particle">
      <joint name="a2_0_3_x" axis="1 0 0"/><joint name="a2_0_3_y" axis="0 1 0"/><joint name="a2_0_3_z" axis="0 0 1"/>
      <geom name="a2_0_3_g"/><site name="flesh_a2_0_3"/>
    </body>
    <body name="a2_1_0" pos="-0.09500 -0.01500 0.25500" childclass="particle">
      <joint name="a2_1_0_x" axis="1 0 0"/><joint name="a2_1_0_y" axis="0 1 0"/><joint name="a2_1_0_z" axis="0 0 1"/>
      <geom name="a2_1_0_g"/><site name="flesh_a2_1_0"/>
    </body>
    <body name="a2_1_1" pos="-0.09500 -0.01500 0.28500" childclass="particle">
      <joint name="a2_1_1_x" axis="1 0 0"/><joint name="a2_1_1_y" axis="0 1 0"/><joint name="a2_1_1_z" axis="0 0 1"/>
      <geom name="a2_1_1_g"/><site name="flesh_a2_1_1"/>
    </body>
    <body name="a2_1_2" pos="-0.09500 -0.01500 0.31500" childclass="particle">
      <joint name="a2_1_2_x" axis="1 0 0"/><joint name="a2_1_2_y" axis="0 1 0"/><joint name="a2_1_2_z" axis="0 0 1"/>
      <geom name="a2_1_2_g"/><site name="flesh_a2_1_2"/>
    </body>
    <body name="a2_1_3" pos="-0.09500 -0.01500 0.34500" childclass="particle">
      <joint name="a2_1_3_x" axis="1 0 0"/><joint name="a2_1_3_y" axis="0 1 0"/><joint name="a2_1_3_z" axis="0 0 1"/>
      <geom name="a2_1_3_g"/><site name="flesh_a2_1_3"/>
    </body>
    <body name="a2_2_0" pos="-0.09500 0.01500 0.25500" childclass="particle">
      <joint name="a2_2_0_x" axis="1 0 0"/><joint name="a2_2_0_y" axis="0 1 0"/><joint name="a2_2_0_z" axis="0 0 1"/>
      <geom name="a2_2_0_g"/><site name="flesh_a2_2_0"/>
    </body>
    <body name="a2_2_1" pos="-0.09500 0.01500 0.28500" childclass="particle">
      <joint name="a2_2_1_x" axis="1 0 0"/><joint name="a2_2_1_y" axis="0 1 0"/><joint name="a2_2_1_z" axis="0 0 1"/>
      <geom name="a2_2_1_g"/><site name="flesh_a2_2_1"/>
    </body>
    <body name="a2_2_2" pos="-0.09500 0.01500 0.31500" childclass="particle">
      <joint name="a2_2_2_x" axis="1 0 0"/><joint name="a2_2_2_y" axis="0 1 0"/><joint name="a2_2_2_z" axis="0 0 1"/>
      <geom name="a2_2_2_g"/><site name="flesh_a2_2_2"/>
    </body>
    <body name="a2_2_3" pos="-0.09500 0.01500 0.34500" childclass="particle">
      <joint name="a2_2_3_x" axis="1 0 0"/><joint name="a2_2_3_y" axis="0 1 0"/><joint name="a2_2_3_z" axis="0 0 1"/>
      <geom name="a2_2_3_g"/><site name="flesh_a2_2_3"/>
    </body>
    <body name="a2_3_0" pos="-0.09500 0.04500 0.25500" childclass="particle">
      <joint name="a2_3_0_x" axis="1 0 0"/><joint name="a2_3_0_y" axis="0 1 0"/><joint name="a2_3_0_z" axis="0 0 1"/>
      <geom name="a2_3_0_g"/><site name="flesh_a2_3_0"/>
    </body>
    <body name="a2_3_1" pos="-0.09500 0.04500 0.28500" childclass="particle">
      <joint name="a2_3_1_x" axis="1 0 0"/><joint name="a2_3_1_y" axis="0 1 0"/><joint name="a2_3_1_z" axis="0 0 1"/>
      <geom name="a2_3_1_g"/><site name="flesh_a2_3_1"/>
    </body>
    <body name="a2_3_2" pos="-0.09500 0.04500 0.31500" childclass="particle">
      <joint name="a2_3_2_x" axis="1 0 0"/><joint name="a2_3_2_y" axis="0 1 0"/><joint name="a2_3_2_z" axis="0 0 1"/>
      <geom name="a2_3_2_g"/><site name="flesh_a2_3_2"/>
    </body>
    <body name="a2_3_3" pos="-0.09500 0.04500 0.34500" childclass="particle">
      <joint name="a2_3_3_x" axis="1 0 0"/><joint name="a2_3_3_y" axis="0 1 0"/><joint name="a2_3_3_z" axis="0 0 1"/>
      <geom name="a2_3_3_g"/><site name="flesh_a2_3_3"/>
    </body>
    <body name="a3_0_0" pos="-0.06500 -0.04500 0.25500" childclass="particle">
      <joint name="a3_0_0_x" axis="1 0 0"/><joint name="a3_0_0_y" axis="0 1 0"/><joint name="a3_0_0_z" axis="0 0 1"/>
      <geom name="a3_0_0_g"/><site name="flesh_a3_0_0"/>
    </body>
    <body name="a3_0_1" pos="-0.06500 -0.04500 0.28500" childclass="particle">
      <joint name="a3_0_1_x" axis="1 0 0"/><joint name="a3_0_1_y" axis="0 1 0"/><joint name="a3_0_1_z" axis="0 0 1"/>
      <geom name="a3_0_1_g"/><site name="flesh_a3_0_1"/>
    </body>
    <body name="a3_0_2" pos="-0.06500 -0.04500 0.31500" childclass="particle">
      <joint name="a3_0_2_x" axis="1 0 0"/><joint name="a3_0_2_y" axis="0 1 0"/><joint name="a3_0_2_z" axis="0 0 1"/>
      <geom name="a3_0_2_g"/><site name="flesh_a3_0_2"/>
    </body>
    <body name="a3_0_3" pos="-0.06500 -0.04500 0.34500" childclass="particle">
      <joint name="a3_0_3_x" axis="1 0 0"/><joint name="a3_0_3_y" axis="0 1 0"/><joint name="a3_0_3_z" axis="0 0 1"/>
      <geom name="a3_0_3_g"/><site name="flesh_a3_0_3"/>
    </body>
    <body name="a3_1_0" pos="-0.06500 -0.01500 0.25500" childclass="particle">
      <joint name="a3_1_0_x" axis="1 0 0"/><joint name="a3_1_0_y" axis="0 1 0"/><joint name="a3_1_0_z" axis="0 0 1"/>
      <geom name="a3_1_0_g"/><site name="flesh_a3_1_0"/>
    </body>
    <body name="a3_1_1" pos="-0.06500 -0.01500 0.28500" childclass="particle">
      <joint name="a3_1_1_x" axis="1 0 0"/><joint name="a3_1_1_y" axis="0 1 0"/><joint name="a3_1_1_z" axis="0 0 1"/>
      <geom name="a3_1_1_g"/><site name="flesh_a3_1_1"/>
    </body>
    <body name="a3_1_2" pos="-0.06500 -0.01500 0.31500" childclass="particle">
      <joint name="a3_1_2_x" axis="1 0 0"/><joint name="a3_1_2_y" axis="0 1 0"/><joint name="a3_1_2_z" axis="0 0 1"/>
      <geom name="a3_1_2_g"/><site name="flesh_a3_1_2"/>
    </body>
    <body name="a3_1_3" pos="-0.06500 -0.01500 0.34500" childclass="particle">
      <joint name="a3_1_3_x" axis="1 0 0"/><joint name="a3_1_3_y" axis="0 1 0"/><joint name="a3_1_3_z" axis="0 0 1"/>
      <geom name="a3_1_3_g"/><site name="flesh_a3_1_3"/>
    </body>
    <body name="a3_2_0" pos="-0.06500 0.01500 0.25500" childclass="particle">
      <joint name="a3_2_0_x" axis="1 0 0"/><joint name="a3_2_0_y" axis="0 1 0"/><joint name="a3_2_0_z" axis="0 0 1"/>
      <geom name="a3_2_0_g"/><site name="flesh_a3_2_0"/>
    </body>
    <body name="a3_2_1" pos="-0.06500 0.01500 0.28500" childclass="particle">
      <joint name="a3_2_1_x" axis="1 0 0"/><joint name="a3_2_1_y" axis="0 1 0"/><joint name="a3_2_1_z" axis="0 0 1"/>
      <geom name="a3_2_1_g"/><site name="flesh_a3_2_1"/>
    </body>
    <body name="a3_2_2" pos="-0.06500 0.01500 0.31500" childclass="particle">
      <joint name="a3_2_2_x" axis="1 0 0"/><joint name="a3_2_2_y" axis="0 1 0"/><joint name="a3_2_2_z" axis="0 0 1"/>
      <geom name="a3_2_2_g"/><site name="flesh_a3_2_2"/>
    </body>
    <body name="a3_2_3" pos="-0.06500 0.01500 0.34500" childclass="particle">
      <joint name="a3_2_3_x" axis="1 0 0"/><joint name="a3_2_3_y" axis="0 1 0"/><joint name="a3_2_3_z" axis="0 0 1"/>
      <geom name="a3_2_3_g"/><site name="flesh_a3_2_3"/>
    </body>
    <body name="a3_3_0" pos="-0.06500 0.04500 0.25500" childclass="particle">
      <joint name="a3_3_0_x" axis="1 0 0"/><joint name="a3_3_0_y" axis="0 1 0"/><joint name="a3_3_0_z" axis="0 0 1"/>
      <geom name="a3_3_0_g"/><site name="flesh_a3_3_0"/>
    </body>
    <body name="a3_3_1" pos="-0.06500 0.04500 0.28500" childclass="particle">
      <joint name="a3_3_1_x" axis="1 0 0"/><joint name="a3_3_1_y" axis="0 1 0"/><joint name="a3_3_1_z" axis="0 0 1"/>
      <geom name="a3_3_1_g"/><site name="flesh_a3_3_1"/>
    </body>
    <body name="a3_3_2" pos="-0.06500 0.04500 0.31500" childclass="particle">
      <joint name="a3_3_2_x" axis="1 0 0"/><joint name="a3_3_2_y" axis="0 1 0"/><joint name="a3_3_2_z" axis="0 0 1"/>
      <geom name="a3_3_2_g"/><site name="flesh_a3_3_2"/>
    </body>
    <body name="a3_3_3" pos="-0.06500 0.04500 0.34500" childclass="particle">
      <joint name="a3_3_3_x" axis="1 0 0"/><joint name="a3_3_3_y" axis="0 1 0"/><joint name="a3_3_3_z" axis="0 0 1"/>
      <geom name="a3_3_3_g"/><site name="flesh_a3_3_3"/>
    </body>
    <body name="b0_0_0" pos="0.06500 -0.04500 0.25500" childclass="particle">
      <joint name="b0_0_0_x" axis="1 0 0"/><joint name="b0_0_0_y" axis="0 1 0"/><joint name="b0_0_0_z" axis="0 0 1"/>
      <geom name="b0_0_0_g"/><site name="flesh_b0_0_0"/>
    </body>
    <body name="b0_0_1" pos="0.06500 -0.04500 0.28500" childclass="particle">
      <joint name="b0_0_1_x" axis="1 0 0"/><joint name="b0_0_1_y" axis="0 1 0"/><joint name="b0_0_1_z" axis="0 0 1"/>
      <geom name="b0_0_1_g"/><site name="flesh_b0_0_1"/>
    </body>
    <body name="b0_0_2" pos="0.06500 -0.04500 0.31500" childclass="particle">
      <joint name="b0_0_2_x" axis="1 0 0"/><joint name="b0_0_2_y" axis="0 1 0"/><joint name="b0_0_2_z" axis="0 0 1"/>
      <geom name="b0_0_2_g"/><site name="flesh_b0_0_2"/>
    </body>
    <body name="b0_0_3" pos="0.06500 -0.04500 0.34500" childclass="particle">
      <joint name="b0_0_3_x" axis="1 0 0"/><joint name="b0_0_3_y" axis="0 1 0"/><joint name="b0_0_3_z" axis="0 0 1"/>
      <geom name="b0_0_3_g"/><site name="flesh_b0_0_3"/>
    </body>
    <body name="b0_1_0" pos="0.06500 -0.01500 0.25500" childclass="particle">
      <joint name="b0_1_0_x" axis="1 0 0"/><joint name="b0_1_0_y" axis="0 1 0"/><joint name="b0_1_0_z" axis="0 0 1"/>
      <geom name="b0_1_0_g"/><site name="flesh_b0_1_0"/>
    </body>
    <body name="b0_1_1" pos="0.06500 -0.01500 0.28500" childclass="particle">
      <joint name="b0_1_1_x" axis="1 0 0"/><joint name="b0_1_1_y" axis="0 1 0"/><joint name="b0_1_1_z" axis="0 0 1"/>
      <geom name="b0_1_1_g"/><site name="flesh_b0_1_1"/>
    </body>
    <body name="b0_1_2" pos="0.06500 -0.01500 0.31500" childclass="particle">
      <joint name="b0_1_2_x" axis="1 0 0"/><joint name="b0_1_2_y" axis="0 1 0"/><joint name="b0_1_2_z" axis="0 0 1"/>
      <geom name="b0_1_2_g"/><site name="flesh_b0_1_2"/>
    </body>
    <body name="b0_1_3" pos="0.06500 -0.01500 0.34500" childclass="particle">
      <joint name="b0_1_3_x" axis="1 0 0"/><joint name="b0_1_3_y" axis="0 1 0"/><joint name="b0_1_3_z" axis="0 0 1"/>
      <geom name="b0_1_3_g"/><site name="flesh_b0_1_3"/>
    </body>
    <body name="b0_2_0" pos="0.06500 0.01500 0.25500" childclass="particle">
      <joint name="b0_2_0_x" axis="1 0 0"/><joint name="b0_2_0_y" axis="0 1 0"/><joint name="b0_2_0_z" axis="0 0 1"/>
      <geom name="b0_2_0_g"/><site name="flesh_b0_2_0"/>
    </body>
    <body name="b0_2_1" pos="0.06500 0.01500 0.28500" childclass="particle">
      <joint name="b0_2_1_x" axis="1 0 0"/><joint name="b0_2_1_y" axis="0 1 0"/><joint name="b0_2_1_z" axis="0 0 1"/>
      <geom name="b0_2_1_g"/><site name="flesh_b0_2_1"/>
    </body>
    <body name="b0_2_2" pos="0.06500 0.01500 0.31500" childclass="particle">
      <joint name="b0_2_2_x" axis="1 0 0"/><joint name="b0_2_2_y" axis="0 1 0"/><joint name="b0_2_2_z" axis="0 0 1"/>
      <geom name="b0_2_2_g"/><site name="flesh_b0_2_2"/>
    </body>
    <body name="b0_2_3" pos="0.06500 0.01500 0.34500" childclass="particle">
      <joint name="b0_2_3_x" axis="1 0 0"/><joint name="b0_2_3_y" axis="0 1 0"/><joint name="b0_2_3_z" axis="0 0 1"/>
      <geom name="b0_2_3_g"/><site name="flesh_b0_2_3"/>
    </body>
    <body name="b0_3_0" pos="0.06500 0.04500 0.25500" childclass="particle">
      <joint name="b0_3_0_x" axis="1 0 0"/><joint name="b0_3_0_y" axis="0 1 0"/><joint name="b0_3_0_z" axis="0 0 1"/>
      <geom name="b0_3_0_g"/><site name="flesh_b0_3_0"/>
    </body>
    <body name="b0_3_1" pos="0.06500 0.04500 0.28500" childclass="particle">
      <joint name="b0_3_1_x" axis="1 0 0"/><joint name="b0_3_1_y" axis="0 1 0"/><joint name="b0_3_1_z" axis="0 0 1"/>
      <geom name="b0_3_1_g"/><site name="flesh_b0_3_1"/>
    </body>
    <body name="b0_3_2" pos="0.06500 0.04500 0.31500" childclass="particle">
      <joint name="b0_3_2_x" axis="1 0 0"/><joint name="b0_3_2_y" axis="0 1 0"/><joint name="b0_3_2_z" axis="0 0 1"/>
      <geom name="b0_3_2_g"/><site name="flesh_b0_3_2"/>
    </body>
    <body name="b0_3_3" pos="0.06500 0.04500 0.34500" childclass="particle">
      <joint name="b0_3_3_x" axis="1 0 0"/><joint name="b0_3_3_y" axis="0 1 0"/><joint name="b0_3_3_z" axis="0 0 1"/>
      <geom name="b0_3_3_g"/><site name="flesh_b0_3_3"/>
    </body>
    <body name="b1_0_0" pos="0.09500 -0.04500 0.25500" childclass="particle">
      <joint name="b1_0_0_x" axis="1 0 0"/><joint name="b1_0_0_y" axis="0 1 0"/><joint name="b1_0_0_z" axis="0 0 1"/>
      <geom name="b1_0_0_g"/><site name="flesh_b1_0_0"/>
    </body>
    <body name="b1_0_1" pos="0.09500 -0.04500 0.28500" childclass="particle">
      <joint name="b1_0_1_x" axis="1 0 0"/><joint name="b1_0_1_y" axis="0 1 0"/><joint name="b1_0_1_z" axis="0 0 1"/>
      <geom name="b1_0_1_g"/><site name="flesh_b1_0_1"/>
    </body>
    <body name="b1_0_2" pos="0.09500 -0.04500 0.31500" childclass="particle">
      <joint name="b1_0_2_x" axis="1 0 0"/><joint name="b1_0_2_y" axis="0 1 0"/><joint name="b1_0_2_z" axis="0 0 1"/>
      <geom name="b1_0_2_g"/><site name="flesh_b1_0_2"/>
    </body>
    <body name="b1_0_3" pos="0.09500 -0.04500 0.34500" childclass="particle">
      <joint name="b1_0_3_x" axis="1 0 0"/><joint name="b1_0_3_y" axis="0 1 0"/><joint name="b1_0_3_z" axis="0 0 1"/>
      <geom name="b1_0_3_g"/><site name="flesh_b1_0_3"/>
    </body>
    <body name="b1_1_0" pos="0.09500 -0.01500 0.25500" childclass="particle">
      <joint name="b1_1_0_x" axis="1 0 0"/><joint name="b1_1_0_y" axis="0 1 0"/><joint name="b1_1_0_z" axis="0 0 1"/>
      <geom name="b1_1_0_g"/><site name="flesh_b1_1_0"/>
    </body>
    <body name="b1_1_1" pos="0.09500 -0.01500 0.28500" childclass="particle">
      <joint name="b1_1_1_x" axis="1 0 0"/><joint name="b1_1_1_y" axis="0 1 0"/><joint name="b1_1_1_z" axis="0 0 1"/>
      <geom name="b1_1_1_g"/><site name="flesh_b1_1_1"/>
    </body>
    <body name="b1_1_2" pos="0.09500 -0.01500 0.31500" childclass="particle">
      <joint name="b1_1_2_x" axis="1 0 0"/><joint name="b1_1_2_y" axis="0 1 0"/><joint name="b1_1_2_z" axis="0 0 1"/>
      <geom name="b1_1_2_g"/><site name="flesh_b1_1_2"/>
    </body>
    <body name="b1_1_3" pos="0.09500 -0.01500 0.34500" childclass="particle">
      <joint name="b1_1_3_x" axis="1 0 0"/><joint name="b1_1_3_y" axis="0 1 0"/><joint name="b1_1_3_z" axis="0 0 1"/>
      <geom name="b1_1_3_g"/><site name="flesh_b1_1_3"/>
    </body>
    <body name="b1_2_0" pos="0.09500 0.01500 0.25500" childclass="particle">
      <joint name="b1_2_0_x" axis="1 0 0"/><joint name="b1_2_0_y" axis="0 1 0"/><joint name="b1_2_0_z" axis="0 0 1"/>
      <geom name="b1_2_0_g"/><site name="flesh_b1_2_0"/>
    </body>
    <body name="b1_2_1" pos="0.09500 0.01500 0.28500" childclass="particle">
      <joint name="b1_2_1_x" axis="1 0 0"/><joint name="b1_2_1_y" axis="0 1 0"/><joint name="b1_2_1_z" axis="0 0 1"/>
      <geom name="b1_2_1_g"/><site name="flesh_b1_2_1"/>
    </body>
    <body name="b1_2_2" pos="0.09500 0.01500 0.31500" childclass="particle">
      <joint name="b1_2_2_x" axis="1 0 0"/><joint name="b1_2_2_y" axis="0 1 0"/><joint name="b1_2_2_z" axis="0 0 1"/>
      <geom name="b1_2_2_g"/><site name="flesh_b1_2_2"/>
    </body>
    <body name="b1_2_3" pos="0.09500 0.01500 0.34500" childclass="particle">
      <joint name="b1_2_3_x" axis="1 0 0"/><joint name="b1_2_3_y" axis="0 1 0"/><joint name="b1_2_3_z" axis="0 0 1"/>
      <geom name="b1_2_3_g"/><site name="flesh_b1_2_3"/>
    </body>
    <body name="b1_3_0" pos="0.09500 0.04500 0.25500" childclass="particle">
      <joint name="b1_3_0_x" axis="1 0 0"/><joint name="b1_3_0_y" axis="0 1 0"/><joint name="b1_3_0_z" axis="0 0 1"/>
      <geom name="b1_3_0_g"/><site name="flesh_b1_3_0"/>
    </body>
    <body name="b1_3_1" pos="0.09500 0.04500 0.28500" childclass="particle">
      <joint name="b1_3_1_x" axis="1 0 0"/><joint name="b1_3_1_y" axis="0 1 0"/><joint name="b1_3_1_z" axis="0 0 1"/>
      <geom name="b1_3_1_g"/><site name="flesh_b1_3_1"/>
    </body>
    <body name="b1_3_2" pos="0.09500 0.04500 0.31500" childclass="particle">
      <joint name="b1_3_2_x" axis="1 0 0"/><joint name="b1_3_2_y" axis="0 1 0"/><joint name="b1_3_2_z" axis="0 0 1"/>
      <geom name="b1_3_2_g"/><site name="flesh_b1_3_2"/>
    </body>
    <body name="b1_3_3" pos="0.09500 0.04500 0.34500" childclass="particle">
      <joint name="b1_3_3_x" axis="1 0 0"/><joint name="b1_3_3_y" axis="0 1 0"/><joint name="b1_3_3_z" axis="0 0 1"/>
      <geom name="b1_3_3_g"/><site name="flesh_b1_3_3"/>
    </body>
    <body name="b2_0_0" pos="0.12500 -0.04500 0.25500" childclass="particle">
      <joint name="b2_0_0_x" axis="1 0 0"/><joint name="b2_0_0_y" axis="0 1 0"/><joint name="b2_0_0_z" axis="0 0 1"/>
      <geom name="b2_0_0_g"/><site name="flesh_b2_0_0"/>
    </body>
    <body name="b2_0_1" pos="0.12500 -0.04500 0.28500" childclass="particle">
      <joint name="b2_0_1_x" axis="1 0 0"/><joint name="b2_0_1_y" axis="0 1 0"/><joint name="b2_0_1_z" axis="0 0 1"/>
      <geom name="b2_0_1_g"/><site name="flesh_b2_0_1"/>
    </body>
    <body name="b2_0_2" pos="0.12500 -0.04500 0.31500" childclass="particle">
      <joint name="b2_0_2_x" axis="1 0 0"/><joint name="b2_0_2_y" axis="0 1 0"/><joint name="b2_0_2_z" axis="0 0 1"/>
      <geom name="b2_0_2_g"/><site name="flesh_b2_0_2"/>
    </body>
    <body name="b2_0_3" pos="0.12500 -0.04500 0.34500" childclass="particle">
      <joint name="b2_0_3_x" axis="1 0 0"/><joint name="b2_0_3_y" axis="0 1 0"/><joint name="b2_0_3_z" axis="0 0 1"/>
      <geom name="b2_0_3_g"/><site name="flesh_b2_0_3"/>
    </body>
    <body name="b2_1_0" pos="0.12500 -0.01500 0.25500" childclass="particle">
      <joint name="b2_1_0_x" axis="1 0 0"/><joint name="b2_1_0_y" axis="0 1 0"/><joint name="b2_1_0_z" axis="0 0 1"/>
      <geom name="b2_1_0_g"/><site name="flesh_b2_1_0"/>
    </body>
    <body name="b2_1_1" pos="0.12500 -0.01500 0.28500" childclass="particle">
      <joint name="b2_1_1_x" axis="1 0 0"/><joint name="b2_1_1_y" axis="0 1 0"/><joint name="b2_1_1_z" axis="0 0 1"/>
      <geom name="b2_1_1_g"/><site name="flesh_b2_1_1"/>
    </body>
    <body name="b2_1_2" pos="0.12500 -0.01500 0.31500" childclass="particle">
      <joint name="b2_1_2_x" axis="1 0 0"/><joint name="b2_1_2_y" axis="0 1 0"/><joint name="b2_1_2_z" axis="0 0 1"/>
      <geom name="b2_1_2_g"/><site name="flesh_b2_1_2"/>
    </body>
    <body name="b2_1_3" pos="0.12500 -0.01500 0.34500" childclass="particle">
      <joint name="b2_1_3_x" axis="1 0 0"/><joint name="b2_1_3_y" axis="0 1 0"/><joint name="b2_1_3_z" axis="0 0 1"/>
      <geom name="b2_1_3_g"/><site name="flesh_b2_1_3"/>
    </body>
    <body name="b2_2_0" pos="0.12500 0.01500 0.25500" childclass="particle">
      <joint name="b2_2_0_x" axis="1 0 0"/><joint name="b2_2_0_y" axis="0 1 0"/><joint name="b2_2_0_z" axis="0 0 1"/>
      <geom name="b2_2_0_g"/><site name="flesh_b2_2_0"/>
    </body>
    <body name="b2_2_1" pos="0.12500 0.01500 0.28500" childclass="particle">
      <joint name="b2_2_1_x" axis="1 0 0"/><joint name="b2_2_1_y" axis="0 1 0"/><joint name="b2_2_1_z" axis="0 0 1"/>
      <geom name="b2_2_1_g"/><site name="flesh_b2_2_1"/>
    </body>
    <body name="b2_2_2" pos="0.12500 0.01500 0.31500" childclass="particle">
      <joint name="b2_2_2_x" axis="1 0 0"/><joint name="b2_2_2_y" axis="0 1 0"/><joint name="b2_2_2_z" axis="0 0 1"/>
      <geom name="b2_2_2_g"/><site name="flesh_b2_2_2"/>
    </body>
    <body name="b2_2_3" pos="0.12500 0.01500 0.34500" childclass="particle">
      <joint name="b2_2_3_x" axis="1 0 0"/><joint name="b2_2_3_y" axis="0 1 0"/><joint name="b2_2_3_z" axis="0 0 1"/>
      <geom name="b2_2_3_g"/><site name="flesh_b2_2_3"/>
    </body>
    <body name="b2_3_0" pos="0.12500 0.04500 0.25500" childclass="particle">
      <joint name="b2_3_0_x" axis="1 0 0"/><joint name="b2_3_0_y" axis="0 1 0"/><joint name="b2_3_0_z" axis="0 0 1"/>
      <geom name="b2_3_0_g"/><site name="flesh_b2_3_0"/>
    </body>
    <body name="b2_3_1" pos="0.12500 0.04500 0.28500" childclass="particle">
      <joint name="b2_3_1_x" axis="1 0 0"/><joint name="b2_3_1_y" axis="0 1 0"/><joint name="b2_3_1_z" axis="0 0 1"/>
      <geom name="b2_3_1_g"/><site name="flesh_b2_3_1"/>
    </body>
    <body name="b2_3_2" pos="0.12500 0.04500 0.31500" childclass="particle">
      <joint name="b2_3_2_x" axis="1 0 0"/><joint name="b2_3_2_y" axis="0 1 0"/><joint name="b2_3_2_z" axis="0 0 1"/>
      <geom name="b2_3_2_g"/><site name="flesh_b2_3_2"/>
    </body>
    <body name="b2_3_3" pos="0.12500 0.04500 0.34500" childclass="particle">
      <joint name="b2_3_3_x" axis="1 0 0"/><joint name="b2_3_3_y" axis="0 1 0"/><joint name="b2_3_3_z" axis="0 0 1"/>
      <geom name="b2_3_3_g"/><site name="flesh_b2_3_3"/>
    </body>
    <body name="b3_0_0" pos="0.15500 -0.04500 0.25500" childclass="particle">
      <joint name="b3_0_0_x" axis="1 0 0"/><joint name="b3_0_0_y" axis="0 1 0"/><joint name="b3_0_0_z" axis="0 0 1"/>
      <geom name="b3_0_0_g"/><site name="flesh_b3_0_0"/>
    </body>
    <body name="b3_0_1" pos="0.15500 -0.04500 0.28500" childclass="particle">
      <joint name="b3_0_1_x" axis="1 0 0"/><joint name="b3_0_1_y" axis="0 1 0"/><joint name="b3_0_1_z" axis="0 0 1"/>
      <geom name="b3_0_1_g"/><site name="flesh_b3_0_1"/>
    </body>
    <body name="b3_0_2" pos="0.15500 -0.04500 0.31500" childclass="particle">
      <joint name="b3_0_2_x" axis="1 0 0"/><joint name="b3_0_2_y" axis="0 1 0"/><joint name="b3_0_2_z" axis="0 0 1"/>
      <geom name="b3_0_2_g"/><site name="flesh_b3_0_2"/>
    </body>
    <body name="b3_0_3" pos="0.15500 -0.04500 0.34500" childclass="particle">
      <joint name="b3_0_3_x" axis="1 0 0"/><joint name="b3_0_3_y" axis="0 1 0"/><joint name="b3_0_3_z" axis="0 0 1"/>
      <geom name="b3_0_3_g"/><site name="flesh_b3_0_3"/>
    </body>
    <body name="b3_1_0" pos="0.15500 -0.01500 0.25500" childclass="particle">
      <joint name="b3_1_0_x" axis="1 0 0"/><joint name="b3_1_0_y" axis="0 1 0"/><joint name="b3_1_0_z" axis="0 0 1"/>
      <geom name="b3_1_0_g"/><site name="flesh_b3_1_0"/>
    </body>
    <body name="b3_1_1" pos="0.15500 -0.01500 0.28500" childclass="particle">
      <joint name="b3_1_1_x" axis="1 0 0"/><joint name="b3_1_1_y" axis="0 1 0"/><joint name="b3_1_1_z" axis="0 0 1"/>
      <geom name="b3_1_1_g"/><site name="flesh_b3_1_1"/>
    </body>
    <body name="b3_1_2" pos="0.15500 -0.01500 0.31500" childclass="particle">
      <joint name="b3_1_2_x" axis="1 0 0"/><joint name="b3_1_2_y" axis="0 1 0"/><joint name="b3_1_2_z" axis="0 0 1"/>
      <geom name="b3_1_2_g"/><site name="flesh_b3_1_2"/>
    </body>
    <body name="b3_1_3" pos="0.15500 -0.01500 0.34500" childclass="particle">
      <joint name="b3_1_3_x" axis="1 0 0"/><joint name="b3_1_3_y" axis="0 1 0"/><joint name="b3_1_3_z" axis="0 0 1"/>
      <geom name="b3_1_3_g"/><site name="flesh_b3_1_3"/>
    </body>
    <body name="b3_2_0" pos="0.15500 0.01500 0.25500" childclass="particle">
      <joint name="b3_2_0_x" axis="1 0 0"/><joint name="b3_2_0_y" axis="0 1 0"/><joint name="b3_2_0_z" axis="0 0 1"/>
      <geom name="b3_2_0_g"/><site name="flesh_b3_2_0"/>
    </body>
    <body name="b3_2_1" pos="0.15500 0.01500 0.28500" childclass="particle">
      <joint name="b3_2_1_x" axis="1 0 0"/><joint name="b3_2_1_y" axis="0 1 0"/><joint name="b3_2_1_z" axis="0 0 1"/>
      <geom name="b3_2_1_g"/><site name="flesh_b3_2_1"/>
    </body>
    <body name="b3_2_2" pos="0.15500 0.01500 0.31500" childclass="particle">
      <joint name="b3_2_2_x" axis="1 0 0"/><joint name="b3_2_2_y" axis="0 1 0"/><joint name="b3_2_2_z" axis="0 0 1"/>
      <geom name="b3_2_2_g"/><site name="flesh_b3_2_2"/>
    </body>
    <body name="b3_2_3" pos="0.15500 0.01500 0.34500" childclass="particle">
      <joint name="b3_2_3_x" axis="1 0 0"/><joint name="b3_2_3_y" axis="0 1 0"/><joint name="b3_2_3_z" axis="0 0 1"/>
      <geom name="b3_2_3_g"/><site name="flesh_b3_2_3"/>
    </body>
    <body name="b3_3_0" pos="0.15500 0.04500 0.25500" childclass="particle">
      <joint name="b3_3_0_x" axis="1 0 0"/><joint name="b3_3_0_y" axis="0 1 0"/><joint name="b3_3_0_z" axis="0 0 1"/>
      <geom name="b3_3_0_g"/><site name="flesh_b3_3_0"/>
    </body>
    <body name="b3_3_1" pos="0.15500 0.04500 0.28500" childclass="particle">
      <joint name="b3_3_1_x" axis="1 0 0"/><joint name="b3_3_1_y" axis="0 1 0"/><joint name="b3_3_1_z" axis="0 0 1"/>
      <geom name="b3_3_1_g"/><site name="flesh_b3_3_1"/>
    </body>
    <body name="b3_3_2" pos="0.15500 0.04500 0.31500" childclass="particle">
      <joint name="b3_3_2_x" axis="1 0 0"/><joint name="b3_3_2_y" axis="0 1 0"/><joint name="b3_3_2_z" axis="0 0 1"/>
      <geom name="b3_3_2_g"/><site name="flesh_b3_3_2"/>
    </body>
    <body name="b3_3_3" pos="0.15500 0.04500 0.34500" childclass="particle">
      <joint name="b3_3_3_x" axis="1 0 0"/><joint name="b3_3_3_y" axis="0 1 0"/><joint name="b3_3_3_z" axis="0 0 1"/>
      <geom name="b3_3_3_g"/><site name="flesh_b3_3_3"/>
    </body>
    <body name="plate_l" pos="-0.24 0 0.3">
      <joint name="plate_l_x" type="slide" axis="1 0 0" damping="40"/>
      <geom name="plate_l" type="box" size="0.01 0.12 0.12" mass="1" rgba="0.4 0.4 0.5 1"/>
    </body>
    <body name="plate_r" pos="0.24 0 0.3">
      <joint name="plate_r_x" type="slide" axis="1 0 0" damping="40"/>
      <geom name="plate_r" type="box" size="0.01 0.12 0.12" mass="1" rgba="0.4 0.4 0.5 1"/>
    </body>
  </worldbody>
  <actuator>
    <position name="plate_l" joint="plate_l_x" kp="3000" ctrlrange="-1 1"/>
    <position name="plate_r" joint="plate_r_x" kp="3000" ctrlrange="-1 1"/>
  </actuator>
  <keyframe>
    <key name="start" time="0" ctrl="0 0"/>
    <key name="touch" time="0.4" ctrl="0.02 -0.02"/>
    <key name="press" time="2.4" ctrl="0.1 -0.1"/>
    <key name="hold" time="4" ctrl="0.1 -0.1"/>
  </keyframe>
</mujoco>
