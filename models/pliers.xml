<!-- Figure 9: a chunk of soft substance (6x3x3 particles on the floor) pinched by two capsule jaws on slide joints and pulled up and away so that it separates, then brought back so it fuses at once (fusion threshold 0). The jaws are flesh obstacles; MuJoCo keeps the particle-floor contacts on small collision spheres -->
<mujoco model="pliers">
  <option timestep="0.002" gravity="0 0 -9.81"/>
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
    <body name="d0_0_0" pos="-0.07500 -0.03000 0.01300" childclass="particle">
      <joint name="d0_0_0_x" axis="1 0 0"/><joint name="d0_0_0_y" axis="0 1 0"/><joint name="d0_0_0_z" axis="0 0 1"/>
      <geom name="d0_0_0_g"/><site name="flesh_d0_0_0"/>
    </body>
    <body name="d0_0_1" pos="-0.07500 -0.03000 0.04300" childclass="particle">
      <joint name="d0_0_1_x" axis="1 0 0"/><joint name="d0_0_1_y" axis="0 1 0"/><joint name="d0_0_1_z" axis="0 0 1"/>
      <geom name="d0_0_1_g"/><site name="flesh_d0_0_1"/>
    </body>
    <body name="d0_0_2" pos="-0.07500 -0.03000 0.07300" childclass="particle">
      <joint name="d0_0_2_x" axis="1 0 0"/><joint name="d0_0_2_y" axis="0 1 0"/><joint name="d0_0_2_z" axis="0 0 1"/>
      <geom name="d0_0_2_g"/><site name="flesh_d0_0_2"/>
    </body>
    <body name="d0_1_0" pos="-0.07500 0.00000 0.01300" childclass="particle">
      <joint name="d0_1_0_x" axis="1 0 0"/><joint name="d0_1_0_y" axis="0 1 0"/><joint name="d0_1_0_z" axis="0 0 1"/>
      <geom name="d0_1_0_g"/><site name="flesh_d0_1_0"/>
    </body>
    <body name="d0_1_1" pos="-0.07500 0.00000 0.04300" childclass="particle">
      <joint name="d0_1_1_x" axis="1 0 0"/><joint name="d0_1_1_y" axis="0 1 0"/><joint name="d0_1_1_z" axis="0 0 1"/>
      <geom name="d0_1_1_g"/><site name="flesh_d0_1_1"/>
    </body>
    <body name="d0_1_2" pos="-0.07500 0.00000 0.07300" childclass="particle">
      <joint name="d0_1_2_x" axis="1 0 0"/><joint name="d0_1_2_y" axis="0 1 0"/><joint name="d0_1_2_z" axis="0 0 1"/>
      <geom name="d0_1_2_g"/><site name="flesh_d0_1_2"/>
    </body>
    <body name="d0_2_0" pos="-0.07500 0.03000 0.01300" childclass="particle">
      <joint name="d0_2_0_x" axis="1 0 0"/><joint name="d0_2_0_y" axis="0 1 0"/><joint name="d0_2_0_z" axis="0 0 1"/>
      <geom name="d0_2_0_g"/><site name="flesh_d0_2_0"/>
    </body>
    <body name="d0_2_1" pos="-0.07500 0.03000 0.04300" childclass="particle">
      <joint name="d0_2_1_x" axis="1 0 0"/><joint name="d0_2_1_y" axis="0 1 0"/><joint name="d0_2_1_z" axis="0 0 1"/>
      <geom name="d0_2_1_g"/><site name="flesh_d0_2_1"/>
    </body>
    <body name="d0_2_2" pos="-0.07500 0.03000 0.07300" childclass="particle">
      <joint name="d0_2_2_x" axis="1 0 0"/><joint name="d0_2_2_y" axis="0 1 0"/><joint name="d0_2_2_z" axis="0 0 1"/>
      <geom name="d0_2_2_g"/><site name="flesh_d0_2_2"/>
    </body>
    <body name="d1_0_0" pos="-0.04500 -0.03000 0.01300" childclass="particle">
      <joint name="d1_0_0_x" axis="1 0 0"/><joint name="d1_0_0_y" axis="0 1 0"/><joint name="d1_0_0_z" axis="0 0 1"/>
      <geom name="d1_0_0_g"/><site name="flesh_d1_0_0"/>
    </body>
    <body name="d1_0_1" pos="-0.04500 -0.03000 0.04300" childclass="particle">
      <joint name="d1_0_1_x" axis="1 0 0"/><joint name="d1_0_1_y" axis="0 1 0"/><joint name="d1_0_1_z" axis="0 0 1"/>
      <geom name="d1_0_1_g"/><site name="flesh_d1_0_1"/>
    </body>
    <body name="d1_0_2" pos="-0.04500 -0.03000 0.07300" childclass="particle">
      <joint name="d1_0_2_x" axis="1 0 0"/><joint name="d1_0_2_y" axis="0 1 0"/><joint name="d1_0_2_z" axis="0 0 1"/>
      <geom name="d1_0_2_g"/><site name="flesh_d1_0_2"/>
    </body>
    <body name="d1_1_0" pos="-0.04500 0.00000 0.01300" childclass="particle">
      <joint name="d1_1_0_x" axis="1 0 0"/><joint name="d1_1_0_y" axis="0 1 0"/><joint name="d1_1_0_z" axis="0 0 1"/>
      <geom name="d1_1_0_g"/><site name="flesh_d1_1_0"/>
    </body>
    <body name="d1_1_1" pos="-0.04500 0.00000 0.04300" childclass="particle">
      <joint name="d1_1_1_x" axis="1 0 0"/><joint name="d1_1_1_y" axis="0 1 0"/><joint name="d1_1_1_z" axis="0 0 1"/>
      <geom name="d1_1_1_g"/><site name="flesh_d1_1_1"/>
    </body>
    <body name="d1_1_2" pos="-0.04500 0.00000 0.07300" childclass="particle">
      <joint name="d1_1_2_x" axis="1 0 0"/><joint name="d1_1_2_y" axis="0 1 0"/><joint name="d1_1_2_z" axis="0 0 1"/>
      <geom name="d1_1_2_g"/><site name="flesh_d1_1_2"/>
    </body>
    <body name="d1_2_0" pos="-0.04500 0.03000 0.01300" childclass="particle">
      <joint name="d1_2_0_x" axis="1 0 0"/><joint name="d1_2_0_y" axis="0 1 0"/><joint name="d1_2_0_z" axis="0 0 1"/>
      <geom name="d1_2_0_g"/><site name="flesh_d1_2_0"/>
    </body>
    <body name="d1_2_1" pos="-0.04500 0.03000 0.04300" childclass="particle">
      <joint name="d1_2_1_x" axis="1 0 0"/><joint name="d1_2_1_y" axis="0 1 0"/><joint name="d1_2_1_z" axis="0 0 1"/>
      <geom name="d1_2_1_g"/><site name="flesh_d1_2_1"/>
    </body>
    <body name="d1_2_2" pos="-0.04500 0.03000 0.07300" childclass="particle">
      <joint name="d1_2_2_x" axis="1 0 0"/><joint name="d1_2_2_y" axis="0 1 0"/><joint name="d1_2_2_z" axis="0 0 1"/>
      <geom name="d1_2_2_g"/><site name="flesh_d1_2_2"/>
    </body>
    <body name="d2_0_0" pos="-0.01500 -0.03000 0.01300" childclass="particle">
      <joint name="d2_0_0_x" axis="1 0 0"/><joint name="d2_0_0_y" axis="0 1 0"/><joint name="d2_0_0_z" axis="0 0 1"/>
      <geom name="d2_0_0_g"/><site name="flesh_d2_0_0"/>
    </body>
    <body name="d2_0_1" pos="-0.01500 -0.03000 0.04300" childclass="particle">
      <joint name="d2_0_1_x" axis="1 0 0"/><joint name="d2_0_1_y" axis="0 1 0"/><joint name="d2_0_1_z" axis="0 0 1"/>
      <geom name="d2_0_1_g"/><site name="flesh_d2_0_1"/>
    </body>
    <body name="d2_0_2" pos="-0.01500 -0.03000 0.07300" childclass="particle">
      <joint name="d2_0_2_x" axis="1 0 0"/><joint name="d2_0_2_y" axis="0 1 0"/><joint name="d2_0_2_z" axis="0 0 1"/>
      <geom name="d2_0_2_g"/><site name="flesh_d2_0_2"/>
    </body>
    <body name="d2_1_0" pos="-0.01500 0.00000 0.01300" childclass="particle">
      <joint name="d2_1_0_x" axis="1 0 0"/><joint name="d2_1_0_y" axis="0 1 0"/><joint name="d2_1_0_z" axis="0 0 1"/>
      <geom name="d2_1_0_g"/><site name="flesh_d2_1_0"/>
    </body>
    <body name="d2_1_1" pos="-0.01500 0.00000 0.04300" childclass="particle">
      <joint name="d2_1_1_x" axis="1 0 0"/><joint name="d2_1_1_y" axis="0 1 0"/><joint name="d2_1_1_z" axis="0 0 1"/>
      <geom name="d2_1_1_g"/><site name="flesh_d2_1_1"/>
    </body>
    <body name="d2_1_2" pos="-0.01500 0.00000 0.07300" childclass="particle">
      <joint name="d2_1_2_x" axis="1 0 0"/><joint name="d2_1_2_y" axis="0 1 0"/><joint name="d2_1_2_z" axis="0 0 1"/>
      <geom name="d2_1_2_g"/><site name="flesh_d2_1_2"/>
    </body>
    <body name="d2_2_0" pos="-0.01500 0.03000 0.01300" childclass="particle">
      <joint name="d2_2_0_x" axis="1 0 0"/><joint name="d2_2_0_y" axis="0 1 0"/><joint name="d2_2_0_z" axis="0 0 1"/>
      <geom name="d2_2_0_g"/><site name="flesh_d2_2_0"/>
    </body>
    <body name="d2_2_1" pos="-0.01500 0.03000 0.04300" childclass="particle">
      <joint name="d2_2_1_x" axis="1 0 0"/><joint name="d2_2_1_y" axis="0 1 0"/><joint name="d2_2_1_z" axis="0 0 1"/>
      <geom name="d2_2_1_g"/><site name="flesh_d2_2_1"/>
    </body>
    <body name="d2_2_2" pos="-0.01500 0.03000 0.07300" childclass="particle">
      <joint name="d2_2_2_x" axis="1 0 0"/><joint name="d2_2_2_y" axis="0 1 0"/><joint name="d2_2_2_z" axis="0 0 1"/>
      <geom name="d2_2_2_g"/><site name="flesh_d2_2_2"/>
    </body>
    <body name="d3_0_0" pos="0.01500 -0.03000 0.01300" childclass="particle">
      <joint name="d3_0_0_x" axis="1 0 0"/><joint name="d3_0_0_y" axis="0 1 0"/><joint name="d3_0_0_z" axis="0 0 1"/>
      <geom name="d3_0_0_g"/><site name="flesh_d3_0_0"/>
    </body>
    <body name="d3_0_1" pos="0.01500 -0.03000 0.04300" childclass="particle">
      <joint name="d3_0_1_x" axis="1 0 0"/><joint name="d3_0_1_y" axis="0 1 0"/><joint name="d3_0_1_z" axis="0 0 1"/>
      <geom name="d3_0_1_g"/><site name="flesh_d3_0_1"/>
    </body>
    <body name="d3_0_2" pos="0.01500 -0.03000 0.07300" childclass="particle">
      <joint name="d3_0_2_x" axis="1 0 0"/><joint name="d3_0_2_y" axis="0 1 0"/><joint name="d3_0_2_z" axis="0 0 1"/>
      <geom name="d3_0_2_g"/><site name="flesh_d3_0_2"/>
    </body>
    <body name="d3_1_0" pos="0.01500 0.00000 0.01300" childclass="particle">
      <joint name="d3_1_0_x" axis="1 0 0"/><joint name="d3_1_0_y" axis="0 1 0"/><joint name="d3_1_0_z" axis="0 0 1"/>
      <geom name="d3_1_0_g"/><site name="flesh_d3_1_0"/>
    </body>
    <body name="d3_1_1" pos="0.01500 0.00000 0.04300" childclass="particle">
      <joint name="d3_1_1_x" axis="1 0 0"/><joint name="d3_1_1_y" axis="0 1 0"/><joint name="d3_1_1_z" axis="0 0 1"/>
      <geom name="d3_1_1_g"/><site name="flesh_d3_1_1"/>
    </body>
    <body name="d3_1_2" pos="0.01500 0.00000 0.07300" childclass="particle">
      <joint name="d3_1_2_x" axis="1 0 0"/><joint name="d3_1_2_y" axis="0 1 0"/><joint name="d3_1_2_z" axis="0 0 1"/>
      <geom name="d3_1_2_g"/><site name="flesh_d3_1_2"/>
    </body>
    <body name="d3_2_0" pos="0.01500 0.03000 0.01300" childclass="particle">
      <joint name="d3_2_0_x" axis="1 0 0"/><joint name="d3_2_0_y" axis="0 1 0"/><joint name="d3_2_0_z" axis="0 0 1"/>
      <geom name="d3_2_0_g"/><site name="flesh_d3_2_0"/>
    </body>
    <body name="d3_2_1" pos="0.01500 0.03000 0.04300" childclass="particle">
      <joint name="d3_2_1_x" axis="1 0 0"/><joint name="d3_2_1_y" axis="0 1 0"/><joint name="d3_2_1_z" axis="0 0 1"/>
      <geom name="d3_2_1_g"/><site name="flesh_d3_2_1"/>
    </body>
    <body name="d3_2_2" pos="0.01500 0.03000 0.07300" childclass="particle">
      <joint name="d3_2_2_x" axis="1 0 0"/><joint name="d3_2_2_y" axis="0 1 0"/><joint name="d3_2_2_z" axis="0 0 1"/>
      <geom name="d3_2_2_g"/><site name="flesh_d3_2_2"/>
    </body>
    <body name="d4_0_0" pos="0.04500 -0.03000 0.01300" childclass="particle">
      <joint name="d4_0_0_x" axis="1 0 0"/><joint name="d4_0_0_y" axis="0 1 0"/><joint name="d4_0_0_z" axis="0 0 1"/>
      <geom name="d4_0_0_g"/><site name="flesh_d4_0_0"/>
    </body>
    <body name="d4_0_1" pos="0.04500 -0.03000 0.04300" childclass="particle">
      <joint name="d4_0_1_x" axis="1 0 0"/><joint name="d4_0_1_y" axis="0 1 0"/><joint name="d4_0_1_z" axis="0 0 1"/>
      <geom name="d4_0_1_g"/><site name="flesh_d4_0_1"/>
    </body>
    <body name="d4_0_2" pos="0.04500 -0.03000 0.07300" childclass="particle">
      <joint name="d4_0_2_x" axis="1 0 0"/><joint name="d4_0_2_y" axis="0 1 0"/><joint name="d4_0_2_z" axis="0 0 1"/>
      <geom name="d4_0_2_g"/><site name="flesh_d4_0_2"/>
    </body>
    <body name="d4_1_0" pos="0.04500 0.00000 0.01300" childclass="particle">
      <joint name="d4_1_0_x" axis="1 0 0"/><joint name="d4_1_0_y" axis="0 1 0"/><joint name="d4_1_0_z" axis="0 0 1"/>
      <geom name="d4_1_0_g"/><site name="flesh_d4_1_0"/>
    </body>
    <body name="d4_1_1" pos="0.04500 0.00000 0.04300" childclass="particle">
      <joint name="d4_1_1_x" axis="1 0 0"/><joint name="d4_1_1_y" axis="0 1 0"/><joint name="d4_1_1_z" axis="0 0 1"/>
      <geom name="d4_1_1_g"/><site name="flesh_d4_1_1"/>
    </body>
    <body name="d4_1_2" pos="0.04500 0.00000 0.07300" childclass="particle">
      <joint name="d4_1_2_x" axis="1 0 0"/><joint name="d4_1_2_y" axis="0 1 0"/><joint name="d4_1_2_z" axis="0 0 1"/>
      <geom name="d4_1_2_g"/><site name="flesh_d4_1_2"/>
    </body>
    <body name="d4_2_0" pos="0.04500 0.03000 0.01300" childclass="particle">
      <joint name="d4_2_0_x" axis="1 0 0"/><joint name="d4_2_0_y" axis="0 1 0"/><joint name="d4_2_0_z" axis="0 0 1"/>
      <geom name="d4_2_0_g"/><site name="flesh_d4_2_0"/>
    </body>
    <body name="d4_2_1" pos="0.04500 0.03000 0.04300" childclass="particle">
      <joint name="d4_2_1_x" axis="1 0 0"/><joint name="d4_2_1_y" axis="0 1 0"/><joint name="d4_2_1_z" axis="0 0 1"/>
      <geom name="d4_2_1_g"/><site name="flesh_d4_2_1"/>
    </body>
    <body name="d4_2_2" pos="0.04500 0.03000 0.07300" childclass="particle">
      <joint name="d4_2_2_x" axis="1 0 0"/><joint name="d4_2_2_y" axis="0 1 0"/><joint name="d4_2_2_z" axis="0 0 1"/>
      <geom name="d4_2_2_g"/><site name="flesh_d4_2_2"/>
    </body>
    <body name="d5_0_0" pos="0.07500 -0.03000 0.01300" childclass="particle">
      <joint name="d5_0_0_x" axis="1 0 0"/><joint name="d5_0_0_y" axis="0 1 0"/><joint name="d5_0_0_z" axis="0 0 1"/>
      <geom name="d5_0_0_g"/><site name="flesh_d5_0_0"/>
    </body>
    <body name="d5_0_1" pos="0.07500 -0.03000 0.04300" childclass="particle">
      <joint name="d5_0_1_x" axis="1 0 0"/><joint name="d5_0_1_y" axis="0 1 0"/><joint name="d5_0_1_z" axis="0 0 1"/>
      <geom name="d5_0_1_g"/><site name="flesh_d5_0_1"/>
    </body>
    <body name="d5_0_2" pos="0.07500 -0.03000 0.07300" childclass="particle">
      <joint name="d5_0_2_x" axis="1 0 0"/><joint name="d5_0_2_y" axis="0 1 0"/><joint name="d5_0_2_z" axis="0 0 1"/>
      <geom name="d5_0_2_g"/><site name="flesh_d5_0_2"/>
    </body>
    <body name="d5_1_0" pos="0.07500 0.00000 0.01300" childclass="particle">
      <joint name="d5_1_0_x" axis="1 0 0"/><joint name="d5_1_0_y" axis="0 1 0"/><joint name="d5_1_0_z" axis="0 0 1"/>
      <geom name="d5_1_0_g"/><site name="flesh_d5_1_0"/>
    </body>
    <body name="d5_1_1" pos="0.07500 0.00000 0.04300" childclass="particle">
      <joint name="d5_1_1_x" axis="1 0 0"/><joint name="d5_1_1_y" axis="0 1 0"/><joint name="d5_1_1_z" axis="0 0 1"/>
      <geom name="d5_1_1_g"/><site name="flesh_d5_1_1"/>
    </body>
    <body name="d5_1_2" pos="0.07500 0.00000 0.07300" childclass="particle">
      <joint name="d5_1_2_x" axis="1 0 0"/><joint name="d5_1_2_y" axis="0 1 0"/><joint name="d5_1_2_z" axis="0 0 1"/>
      <geom name="d5_1_2_g"/><site name="flesh_d5_1_2"/>
    </body>
    <body name="d5_2_0" pos="0.07500 0.03000 0.01300" childclass="particle">
      <joint name="d5_2_0_x" axis="1 0 0"/><joint name="d5_2_0_y" axis="0 1 0"/><joint name="d5_2_0_z" axis="0 0 1"/>
      <geom name="d5_2_0_g"/><site name="flesh_d5_2_0"/>
    </body>
    <body name="d5_2_1" pos="0.07500 0.03000 0.04300" childclass="particle">
      <joint name="d5_2_1_x" axis="1 0 0"/><joint name="d5_2_1_y" axis="0 1 0"/><joint name="d5_2_1_z" axis="0 0 1"/>
      <geom name="d5_2_1_g"/><site name="flesh_d5_2_1"/>
    </body>
    <body name="d5_2_2" pos="0.07500 0.03000 0.07300" childclass="particle">
      <joint name="d5_2_2_x" axis="1 0 0"/><joint name="d5_2_2_y" axis="0 1 0"/><joint name="d5_2_2_z" axis="0 0 1"/>
      <geom name="d5_2_2_g"/><site name="flesh_d5_2_2"/>
    </body>
    <body name="pliers" pos="0.06 0 0.0430">
      <joint name="pliers_x" type="slide" axis="1 0 0" damping="50"/>
      <joint name="pliers_z" type="slide" axis="0 0 1" damping="50"/>
      <geom name="pliers_hinge" type="sphere" size="0.01" pos="0 0 0.25" mass="0.5"
            contype="0" conaffinity="0" rgba="0.5 0.5 0.5 1"/>
      <body name="jaw_l" pos="0 -0.09 0">
        <joint name="jaw_l_y" type="slide" axis="0 1 0" damping="50"/>
        <geom name="jaw_l" type="capsule" fromto="-0.05 0 0 0.05 0 0" size="0.012" mass="0.3"
              contype="0" conaffinity="0" rgba="0.6 0.6 0.7 1"/>
      </body>
      <body name="jaw_r" pos="0 0.09 0">
        <joint name="jaw_r_y" type="slide" axis="0 1 0" damping="50"/>
        <geom name="jaw_r" type="capsule" fromto="-0.05 0 0 0.05 0 0" size="0.012" mass="0.3"
              contype="0" conaffinity="0" rgba="0.6 0.6 0.7 1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="pliers_x" joint="pliers_x" kp="4000" ctrlrange="-1 1"/>
    <position name="pliers_z" joint="pliers_z" kp="4000" ctrlrange="-1 1"/>
    <position name="jaw_l" joint="jaw_l_y" kp="4000" ctrlrange="-1 1"/>
    <position name="jaw_r" joint="jaw_r_y" kp="4000" ctrlrange="-1 1"/>
  </actuator>
  <keyframe>
    <key name="open" time="0" ctrl="0 0 0 0"/>
    <key name="settle" time="0.3" ctrl="0 0 0 0"/>
    <key name="pinch" time="1.0" ctrl="0 0 0.077 -0.077"/>
    <key name="lift" time="2.0" ctrl="0.12 0.12 0.077 -0.077"/>
    <key name="hold" time="2.5" ctrl="0.12 0.12 0.077 -0.077"/>
    <key name="back" time="3.5" ctrl="0.0 0.02 0.077 -0.077"/>
    <key name="rest" time="4.0" ctrl="0.0 0.02 0.077 -0.077"/>
  </keyframe>
</mujoco>
