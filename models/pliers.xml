<!-- Figure 9: a chunk of soft substance (two blobs of particles joined by a thin neck, on the floor) whose right blob is grabbed by two jaws and lifted 15 cm and held there for a second (the neck stretched under it), then pulled away in the air until the neck tears and the surface separates, then brought back down against the left blob so it fuses at once (fusion threshold 0), and released. Each jaw has two capsule teeth along the blob's sides (x) at the height of its widest section: they squeeze it from both sides (y) and hold it up by Coulomb friction alone (mu = 3, rubbered teeth; nothing is under the piece). The teeth are flesh obstacles; the pliers body and jaws have gravity compensation (position actuators in x, z and per jaw in y). MuJoCo keeps the particle-floor contacts on small collision spheres: the left blob's are rough (it stays put), the neck's and right blob's slippery -->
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
      <geom type="sphere" size="0.012" mass="0.01" rgba="0.9 0.8 0.5 0.2" friction="1.0"/>
      <site type="sphere" size="0.03"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="grid" friction="0.05"/>
    <body name="l0_0_0" pos="-0.15000 -0.04500 0.01300" childclass="particle">
      <joint name="l0_0_0_x" axis="1 0 0"/><joint name="l0_0_0_y" axis="0 1 0"/><joint name="l0_0_0_z" axis="0 0 1"/>
      <geom name="l0_0_0_g"/><site name="flesh_l0_0_0"/>
    </body>
    <body name="l0_1_0" pos="-0.15000 -0.01500 0.01300" childclass="particle">
      <joint name="l0_1_0_x" axis="1 0 0"/><joint name="l0_1_0_y" axis="0 1 0"/><joint name="l0_1_0_z" axis="0 0 1"/>
      <geom name="l0_1_0_g"/><site name="flesh_l0_1_0"/>
    </body>
    <body name="l0_2_0" pos="-0.15000 0.01500 0.01300" childclass="particle">
      <joint name="l0_2_0_x" axis="1 0 0"/><joint name="l0_2_0_y" axis="0 1 0"/><joint name="l0_2_0_z" axis="0 0 1"/>
      <geom name="l0_2_0_g"/><site name="flesh_l0_2_0"/>
    </body>
    <body name="l0_3_0" pos="-0.15000 0.04500 0.01300" childclass="particle">
      <joint name="l0_3_0_x" axis="1 0 0"/><joint name="l0_3_0_y" axis="0 1 0"/><joint name="l0_3_0_z" axis="0 0 1"/>
      <geom name="l0_3_0_g"/><site name="flesh_l0_3_0"/>
    </body>
    <body name="l1_0_0" pos="-0.12000 -0.04500 0.01300" childclass="particle">
      <joint name="l1_0_0_x" axis="1 0 0"/><joint name="l1_0_0_y" axis="0 1 0"/><joint name="l1_0_0_z" axis="0 0 1"/>
      <geom name="l1_0_0_g"/><site name="flesh_l1_0_0"/>
    </body>
    <body name="l1_1_0" pos="-0.12000 -0.01500 0.01300" childclass="particle">
      <joint name="l1_1_0_x" axis="1 0 0"/><joint name="l1_1_0_y" axis="0 1 0"/><joint name="l1_1_0_z" axis="0 0 1"/>
      <geom name="l1_1_0_g"/><site name="flesh_l1_1_0"/>
    </body>
    <body name="l1_2_0" pos="-0.12000 0.01500 0.01300" childclass="particle">
      <joint name="l1_2_0_x" axis="1 0 0"/><joint name="l1_2_0_y" axis="0 1 0"/><joint name="l1_2_0_z" axis="0 0 1"/>
      <geom name="l1_2_0_g"/><site name="flesh_l1_2_0"/>
    </body>
    <body name="l1_3_0" pos="-0.12000 0.04500 0.01300" childclass="particle">
      <joint name="l1_3_0_x" axis="1 0 0"/><joint name="l1_3_0_y" axis="0 1 0"/><joint name="l1_3_0_z" axis="0 0 1"/>
      <geom name="l1_3_0_g"/><site name="flesh_l1_3_0"/>
    </body>
    <body name="l2_0_0" pos="-0.09000 -0.04500 0.01300" childclass="particle">
      <joint name="l2_0_0_x" axis="1 0 0"/><joint name="l2_0_0_y" axis="0 1 0"/><joint name="l2_0_0_z" axis="0 0 1"/>
      <geom name="l2_0_0_g"/><site name="flesh_l2_0_0"/>
    </body>
    <body name="l2_1_0" pos="-0.09000 -0.01500 0.01300" childclass="particle">
      <joint name="l2_1_0_x" axis="1 0 0"/><joint name="l2_1_0_y" axis="0 1 0"/><joint name="l2_1_0_z" axis="0 0 1"/>
      <geom name="l2_1_0_g"/><site name="flesh_l2_1_0"/>
    </body>
    <body name="l2_2_0" pos="-0.09000 0.01500 0.01300" childclass="particle">
      <joint name="l2_2_0_x" axis="1 0 0"/><joint name="l2_2_0_y" axis="0 1 0"/><joint name="l2_2_0_z" axis="0 0 1"/>
      <geom name="l2_2_0_g"/><site name="flesh_l2_2_0"/>
    </body>
    <body name="l2_3_0" pos="-0.09000 0.04500 0.01300" childclass="particle">
      <joint name="l2_3_0_x" axis="1 0 0"/><joint name="l2_3_0_y" axis="0 1 0"/><joint name="l2_3_0_z" axis="0 0 1"/>
      <geom name="l2_3_0_g"/><site name="flesh_l2_3_0"/>
    </body>
    <body name="l3_0_0" pos="-0.06000 -0.04500 0.01300" childclass="particle">
      <joint name="l3_0_0_x" axis="1 0 0"/><joint name="l3_0_0_y" axis="0 1 0"/><joint name="l3_0_0_z" axis="0 0 1"/>
      <geom name="l3_0_0_g"/><site name="flesh_l3_0_0"/>
    </body>
    <body name="l3_1_0" pos="-0.06000 -0.01500 0.01300" childclass="particle">
      <joint name="l3_1_0_x" axis="1 0 0"/><joint name="l3_1_0_y" axis="0 1 0"/><joint name="l3_1_0_z" axis="0 0 1"/>
      <geom name="l3_1_0_g"/><site name="flesh_l3_1_0"/>
    </body>
    <body name="l3_2_0" pos="-0.06000 0.01500 0.01300" childclass="particle">
      <joint name="l3_2_0_x" axis="1 0 0"/><joint name="l3_2_0_y" axis="0 1 0"/><joint name="l3_2_0_z" axis="0 0 1"/>
      <geom name="l3_2_0_g"/><site name="flesh_l3_2_0"/>
    </body>
    <body name="l3_3_0" pos="-0.06000 0.04500 0.01300" childclass="particle">
      <joint name="l3_3_0_x" axis="1 0 0"/><joint name="l3_3_0_y" axis="0 1 0"/><joint name="l3_3_0_z" axis="0 0 1"/>
      <geom name="l3_3_0_g"/><site name="flesh_l3_3_0"/>
    </body>
    <body name="l4_0_0" pos="-0.03000 -0.04500 0.01300" childclass="particle">
      <joint name="l4_0_0_x" axis="1 0 0"/><joint name="l4_0_0_y" axis="0 1 0"/><joint name="l4_0_0_z" axis="0 0 1"/>
      <geom name="l4_0_0_g"/><site name="flesh_l4_0_0"/>
    </body>
    <body name="l4_1_0" pos="-0.03000 -0.01500 0.01300" childclass="particle">
      <joint name="l4_1_0_x" axis="1 0 0"/><joint name="l4_1_0_y" axis="0 1 0"/><joint name="l4_1_0_z" axis="0 0 1"/>
      <geom name="l4_1_0_g"/><site name="flesh_l4_1_0"/>
    </body>
    <body name="l4_2_0" pos="-0.03000 0.01500 0.01300" childclass="particle">
      <joint name="l4_2_0_x" axis="1 0 0"/><joint name="l4_2_0_y" axis="0 1 0"/><joint name="l4_2_0_z" axis="0 0 1"/>
      <geom name="l4_2_0_g"/><site name="flesh_l4_2_0"/>
    </body>
    <body name="l4_3_0" pos="-0.03000 0.04500 0.01300" childclass="particle">
      <joint name="l4_3_0_x" axis="1 0 0"/><joint name="l4_3_0_y" axis="0 1 0"/><joint name="l4_3_0_z" axis="0 0 1"/>
      <geom name="l4_3_0_g"/><site name="flesh_l4_3_0"/>
    </body>
    <body name="l0_0_1" pos="-0.13500 -0.03000 0.03421" childclass="particle">
      <joint name="l0_0_1_x" axis="1 0 0"/><joint name="l0_0_1_y" axis="0 1 0"/><joint name="l0_0_1_z" axis="0 0 1"/>
      <geom name="l0_0_1_g"/><site name="flesh_l0_0_1"/>
    </body>
    <body name="l0_1_1" pos="-0.13500 0.00000 0.03421" childclass="particle">
      <joint name="l0_1_1_x" axis="1 0 0"/><joint name="l0_1_1_y" axis="0 1 0"/><joint name="l0_1_1_z" axis="0 0 1"/>
      <geom name="l0_1_1_g"/><site name="flesh_l0_1_1"/>
    </body>
    <body name="l0_2_1" pos="-0.13500 0.03000 0.03421" childclass="particle">
      <joint name="l0_2_1_x" axis="1 0 0"/><joint name="l0_2_1_y" axis="0 1 0"/><joint name="l0_2_1_z" axis="0 0 1"/>
      <geom name="l0_2_1_g"/><site name="flesh_l0_2_1"/>
    </body>
    <body name="l1_0_1" pos="-0.10500 -0.03000 0.03421" childclass="particle">
      <joint name="l1_0_1_x" axis="1 0 0"/><joint name="l1_0_1_y" axis="0 1 0"/><joint name="l1_0_1_z" axis="0 0 1"/>
      <geom name="l1_0_1_g"/><site name="flesh_l1_0_1"/>
    </body>
    <body name="l1_1_1" pos="-0.10500 0.00000 0.03421" childclass="particle">
      <joint name="l1_1_1_x" axis="1 0 0"/><joint name="l1_1_1_y" axis="0 1 0"/><joint name="l1_1_1_z" axis="0 0 1"/>
      <geom name="l1_1_1_g"/><site name="flesh_l1_1_1"/>
    </body>
    <body name="l1_2_1" pos="-0.10500 0.03000 0.03421" childclass="particle">
      <joint name="l1_2_1_x" axis="1 0 0"/><joint name="l1_2_1_y" axis="0 1 0"/><joint name="l1_2_1_z" axis="0 0 1"/>
      <geom name="l1_2_1_g"/><site name="flesh_l1_2_1"/>
    </body>
    <body name="l2_0_1" pos="-0.07500 -0.03000 0.03421" childclass="particle">
      <joint name="l2_0_1_x" axis="1 0 0"/><joint name="l2_0_1_y" axis="0 1 0"/><joint name="l2_0_1_z" axis="0 0 1"/>
      <geom name="l2_0_1_g"/><site name="flesh_l2_0_1"/>
    </body>
    <body name="l2_1_1" pos="-0.07500 0.00000 0.03421" childclass="particle">
      <joint name="l2_1_1_x" axis="1 0 0"/><joint name="l2_1_1_y" axis="0 1 0"/><joint name="l2_1_1_z" axis="0 0 1"/>
      <geom name="l2_1_1_g"/><site name="flesh_l2_1_1"/>
    </body>
    <body name="l2_2_1" pos="-0.07500 0.03000 0.03421" childclass="particle">
      <joint name="l2_2_1_x" axis="1 0 0"/><joint name="l2_2_1_y" axis="0 1 0"/><joint name="l2_2_1_z" axis="0 0 1"/>
      <geom name="l2_2_1_g"/><site name="flesh_l2_2_1"/>
    </body>
    <body name="l3_0_1" pos="-0.04500 -0.03000 0.03421" childclass="particle">
      <joint name="l3_0_1_x" axis="1 0 0"/><joint name="l3_0_1_y" axis="0 1 0"/><joint name="l3_0_1_z" axis="0 0 1"/>
      <geom name="l3_0_1_g"/><site name="flesh_l3_0_1"/>
    </body>
    <body name="l3_1_1" pos="-0.04500 0.00000 0.03421" childclass="particle">
      <joint name="l3_1_1_x" axis="1 0 0"/><joint name="l3_1_1_y" axis="0 1 0"/><joint name="l3_1_1_z" axis="0 0 1"/>
      <geom name="l3_1_1_g"/><site name="flesh_l3_1_1"/>
    </body>
    <body name="l3_2_1" pos="-0.04500 0.03000 0.03421" childclass="particle">
      <joint name="l3_2_1_x" axis="1 0 0"/><joint name="l3_2_1_y" axis="0 1 0"/><joint name="l3_2_1_z" axis="0 0 1"/>
      <geom name="l3_2_1_g"/><site name="flesh_l3_2_1"/>
    </body>
    <body name="n0" pos="0.00000 0.00000 0.01300" childclass="particle">
      <joint name="n0_x" axis="1 0 0"/><joint name="n0_y" axis="0 1 0"/><joint name="n0_z" axis="0 0 1"/>
      <geom name="n0_g" friction="0.05"/><site name="flesh_n0"/>
    </body>
    <body name="n1" pos="0.03000 0.00000 0.01300" childclass="particle">
      <joint name="n1_x" axis="1 0 0"/><joint name="n1_y" axis="0 1 0"/><joint name="n1_z" axis="0 0 1"/>
      <geom name="n1_g" friction="0.05"/><site name="flesh_n1"/>
    </body>
    <body name="r0_0_0" pos="0.06000 -0.04500 0.01300" childclass="particle">
      <joint name="r0_0_0_x" axis="1 0 0"/><joint name="r0_0_0_y" axis="0 1 0"/><joint name="r0_0_0_z" axis="0 0 1"/>
      <geom name="r0_0_0_g" friction="0.05"/><site name="flesh_r0_0_0"/>
    </body>
    <body name="r0_1_0" pos="0.06000 -0.01500 0.01300" childclass="particle">
      <joint name="r0_1_0_x" axis="1 0 0"/><joint name="r0_1_0_y" axis="0 1 0"/><joint name="r0_1_0_z" axis="0 0 1"/>
      <geom name="r0_1_0_g" friction="0.05"/><site name="flesh_r0_1_0"/>
    </body>
    <body name="r0_2_0" pos="0.06000 0.01500 0.01300" childclass="particle">
      <joint name="r0_2_0_x" axis="1 0 0"/><joint name="r0_2_0_y" axis="0 1 0"/><joint name="r0_2_0_z" axis="0 0 1"/>
      <geom name="r0_2_0_g" friction="0.05"/><site name="flesh_r0_2_0"/>
    </body>
    <body name="r0_3_0" pos="0.06000 0.04500 0.01300" childclass="particle">
      <joint name="r0_3_0_x" axis="1 0 0"/><joint name="r0_3_0_y" axis="0 1 0"/><joint name="r0_3_0_z" axis="0 0 1"/>
      <geom name="r0_3_0_g" friction="0.05"/><site name="flesh_r0_3_0"/>
    </body>
    <body name="r1_0_0" pos="0.09000 -0.04500 0.01300" childclass="particle">
      <joint name="r1_0_0_x" axis="1 0 0"/><joint name="r1_0_0_y" axis="0 1 0"/><joint name="r1_0_0_z" axis="0 0 1"/>
      <geom name="r1_0_0_g" friction="0.05"/><site name="flesh_r1_0_0"/>
    </body>
    <body name="r1_1_0" pos="0.09000 -0.01500 0.01300" childclass="particle">
      <joint name="r1_1_0_x" axis="1 0 0"/><joint name="r1_1_0_y" axis="0 1 0"/><joint name="r1_1_0_z" axis="0 0 1"/>
      <geom name="r1_1_0_g" friction="0.05"/><site name="flesh_r1_1_0"/>
    </body>
    <body name="r1_2_0" pos="0.09000 0.01500 0.01300" childclass="particle">
      <joint name="r1_2_0_x" axis="1 0 0"/><joint name="r1_2_0_y" axis="0 1 0"/><joint name="r1_2_0_z" axis="0 0 1"/>
      <geom name="r1_2_0_g" friction="0.05"/><site name="flesh_r1_2_0"/>
    </body>
    <body name="r1_3_0" pos="0.09000 0.04500 0.01300" childclass="particle">
      <joint name="r1_3_0_x" axis="1 0 0"/><joint name="r1_3_0_y" axis="0 1 0"/><joint name="r1_3_0_z" axis="0 0 1"/>
      <geom name="r1_3_0_g" friction="0.05"/><site name="flesh_r1_3_0"/>
    </body>
    <body name="r2_0_0" pos="0.12000 -0.04500 0.01300" childclass="particle">
      <joint name="r2_0_0_x" axis="1 0 0"/><joint name="r2_0_0_y" axis="0 1 0"/><joint name="r2_0_0_z" axis="0 0 1"/>
      <geom name="r2_0_0_g" friction="0.05"/><site name="flesh_r2_0_0"/>
    </body>
    <body name="r2_1_0" pos="0.12000 -0.01500 0.01300" childclass="particle">
      <joint name="r2_1_0_x" axis="1 0 0"/><joint name="r2_1_0_y" axis="0 1 0"/><joint name="r2_1_0_z" axis="0 0 1"/>
      <geom name="r2_1_0_g" friction="0.05"/><site name="flesh_r2_1_0"/>
    </body>
    <body name="r2_2_0" pos="0.12000 0.01500 0.01300" childclass="particle">
      <joint name="r2_2_0_x" axis="1 0 0"/><joint name="r2_2_0_y" axis="0 1 0"/><joint name="r2_2_0_z" axis="0 0 1"/>
      <geom name="r2_2_0_g" friction="0.05"/><site name="flesh_r2_2_0"/>
    </body>
    <body name="r2_3_0" pos="0.12000 0.04500 0.01300" childclass="particle">
      <joint name="r2_3_0_x" axis="1 0 0"/><joint name="r2_3_0_y" axis="0 1 0"/><joint name="r2_3_0_z" axis="0 0 1"/>
      <geom name="r2_3_0_g" friction="0.05"/><site name="flesh_r2_3_0"/>
    </body>
    <body name="r0_0_1" pos="0.07500 -0.03000 0.03421" childclass="particle">
      <joint name="r0_0_1_x" axis="1 0 0"/><joint name="r0_0_1_y" axis="0 1 0"/><joint name="r0_0_1_z" axis="0 0 1"/>
      <geom name="r0_0_1_g" friction="0.05"/><site name="flesh_r0_0_1"/>
    </body>
    <body name="r0_1_1" pos="0.07500 0.00000 0.03421" childclass="particle">
      <joint name="r0_1_1_x" axis="1 0 0"/><joint name="r0_1_1_y" axis="0 1 0"/><joint name="r0_1_1_z" axis="0 0 1"/>
      <geom name="r0_1_1_g" friction="0.05"/><site name="flesh_r0_1_1"/>
    </body>
    <body name="r0_2_1" pos="0.07500 0.03000 0.03421" childclass="particle">
      <joint name="r0_2_1_x" axis="1 0 0"/><joint name="r0_2_1_y" axis="0 1 0"/><joint name="r0_2_1_z" axis="0 0 1"/>
      <geom name="r0_2_1_g" friction="0.05"/><site name="flesh_r0_2_1"/>
    </body>
    <body name="r1_0_1" pos="0.10500 -0.03000 0.03421" childclass="particle">
      <joint name="r1_0_1_x" axis="1 0 0"/><joint name="r1_0_1_y" axis="0 1 0"/><joint name="r1_0_1_z" axis="0 0 1"/>
      <geom name="r1_0_1_g" friction="0.05"/><site name="flesh_r1_0_1"/>
    </body>
    <body name="r1_1_1" pos="0.10500 0.00000 0.03421" childclass="particle">
      <joint name="r1_1_1_x" axis="1 0 0"/><joint name="r1_1_1_y" axis="0 1 0"/><joint name="r1_1_1_z" axis="0 0 1"/>
      <geom name="r1_1_1_g" friction="0.05"/><site name="flesh_r1_1_1"/>
    </body>
    <body name="r1_2_1" pos="0.10500 0.03000 0.03421" childclass="particle">
      <joint name="r1_2_1_x" axis="1 0 0"/><joint name="r1_2_1_y" axis="0 1 0"/><joint name="r1_2_1_z" axis="0 0 1"/>
      <geom name="r1_2_1_g" friction="0.05"/><site name="flesh_r1_2_1"/>
    </body>
    <body name="pliers" pos="0 0 0.017" gravcomp="1">
      <joint name="pliers_x" type="slide" axis="1 0 0" damping="50"/>
      <joint name="pliers_z" type="slide" axis="0 0 1" damping="50"/>
      <geom name="pliers_hinge" type="sphere" size="0.01" pos="0.1050 0 0.2" mass="0.5"
            contype="0" conaffinity="0" rgba="0.5 0.5 0.5 1"/>
      <body name="jaw_l" pos="0 -0.190 0" gravcomp="1">
        <joint name="jaw_l_y" type="slide" axis="0 1 0" damping="50"/>
        <geom name="jaw_l_bar" type="capsule" fromto="0.1050 -0.02 0 0.1050 -0.02 0.2"
              size="0.008" mass="0.3" contype="0" conaffinity="0" rgba="0.6 0.6 0.7 1"/>
        <geom name="jaw_l_a" type="capsule" fromto="0.0450 0 -0.009 0.1650 0 -0.009"
              size="0.008" mass="0.05" contype="0" conaffinity="0" friction="3"
              rgba="0.6 0.6 0.7 1"/>
        <geom name="jaw_l_b" type="capsule" fromto="0.0450 0 0.009 0.1650 0 0.009"
              size="0.008" mass="0.05" contype="0" conaffinity="0" friction="3"
              rgba="0.6 0.6 0.7 1"/>
      </body>
      <body name="jaw_r" pos="0 0.190 0" gravcomp="1">
        <joint name="jaw_r_y" type="slide" axis="0 1 0" damping="50"/>
        <geom name="jaw_r_bar" type="capsule" fromto="0.1050 0.02 0 0.1050 0.02 0.2"
              size="0.008" mass="0.3" contype="0" conaffinity="0" rgba="0.6 0.6 0.7 1"/>
        <geom name="jaw_r_a" type="capsule" fromto="0.0450 0 -0.009 0.1650 0 -0.009"
              size="0.008" mass="0.05" contype="0" conaffinity="0" friction="3"
              rgba="0.6 0.6 0.7 1"/>
        <geom name="jaw_r_b" type="capsule" fromto="0.0450 0 0.009 0.1650 0 0.009"
              size="0.008" mass="0.05" contype="0" conaffinity="0" friction="3"
              rgba="0.6 0.6 0.7 1"/>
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
    <key name="settle" time="0.2" ctrl="0 0 0 0"/>
    <key name="close" time="0.6" ctrl="0 0 0.13 -0.13"/>
    <key name="squeezed" time="0.7" ctrl="0 0 0.13 -0.13"/>
    <key name="lift" time="1.5" ctrl="0 0.15 0.13 -0.13"/>
    <key name="lifted" time="1.55" ctrl="0 0.15 0.13 -0.13"/>
    <key name="hold" time="2.5" ctrl="0 0.15 0.13 -0.13"/>
    <key name="pull" time="3.0" ctrl="0.12 0.15 0.13 -0.13"/>
    <key name="back" time="3.5" ctrl="-0.025 0 0.13 -0.13"/>
    <key name="fused" time="3.65" ctrl="-0.025 0 0.13 -0.13"/>
    <key name="release" time="4.0" ctrl="-0.025 0 0 0"/>
  </keyframe>
</mujoco>
