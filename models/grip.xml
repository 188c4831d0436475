<!-- A hand that grips (issue 9): two fleshy finger pads (flat triangle skeletons on the
     finger bodies, the flesh layer of grip.toml) on slide joints of a hand
     pinch a rigid capsule lying on the floor and lift it against gravity. The capsule is a
     flesh obstacle: only Coulomb friction between the pads' skin and it holds it up (mu = 1,
     the geoms' own friction combined by MuJoCo's rule). The capsule-floor contact is MuJoCo's. -->
<mujoco model="grip">
  <option timestep="0.002" integrator="implicitfast"/>
  <visual><headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.3 0.4 0.5"
             width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="1 1 0.05" material="grid"/>
    <body name="bar" pos="0 0 0.02">
      <freejoint name="bar_free"/>
      <geom name="bar" type="capsule" fromto="-0.07 0 0 0.07 0 0" size="0.02" mass="0.2"
            rgba="0.85 0.6 0.2 1"/>
    </body>
    <body name="hand" pos="0 0 0.02" gravcomp="1">
      <joint name="hand_z" type="slide" axis="0 0 1" damping="20"/>
      <geom name="palm" type="box" size="0.05 0.075 0.01" pos="0 0 0.09" mass="0.3"
            contype="0" conaffinity="0" rgba="0.6 0.6 0.7 1"/>
      <body name="finger_l" pos="0 -0.065 0" gravcomp="1">
        <joint name="finger_l_y" type="slide" axis="0 1 0" damping="5"/>
        <geom name="bone_l" type="capsule" fromto="0 0 0 0 0 0.08" size="0.006" mass="0.05"
              contype="0" conaffinity="0" rgba="0.6 0.6 0.7 1"/>
      </body>
      <body name="finger_r" pos="0 0.065 0" gravcomp="1">
        <joint name="finger_r_y" type="slide" axis="0 1 0" damping="5"/>
        <geom name="bone_r" type="capsule" fromto="0 0 0 0 0 0.08" size="0.006" mass="0.05"
              contype="0" conaffinity="0" rgba="0.6 0.6 0.7 1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="hand_z" joint="hand_z" kp="2000" ctrlrange="-1 1"/>
    <position name="finger_l" joint="finger_l_y" kp="300" ctrlrange="-1 1"/>
    <position name="finger_r" joint="finger_r_y" kp="300" ctrlrange="-1 1"/>
  </actuator>
  <keyframe>
    <key name="open" time="0" ctrl="0 0 0"/>
    <key name="reach" time="0.2" ctrl="0 0 0"/>
    <key name="pinch" time="0.6" ctrl="0 0.042 -0.042"/>
    <key name="squeezed" time="0.8" ctrl="0 0.042 -0.042"/>
    <key name="lift" time="1.3" ctrl="0.08 0.042 -0.042"/>
    <key name="lifted" time="1.35" ctrl="0.08 0.042 -0.042"/>
    <key name="hold" time="2.5" ctrl="0.08 0.042 -0.042"/>
  </keyframe>
</mujoco>
