<!-- An articulated humanoid coated with flesh (section 5.1): it bobs and swings its arms,
     presses its right hand into its belly and lets go, while belly and buttocks jiggle and
     the biceps bulge as the elbows bend. The layer description is character.toml, the
     keyframes character_keys.csv. The torso rides a vertical slide joint ("bounce", a stiff
     position actuator) so that the flesh points on it have something to lag behind; arms
     and legs are hinges driven by position actuators. Every geom is collision-free
     (contype = conaffinity = 0): the geoms only carry mass and inertia, flesh computes all
     contacts (hand against belly). -->
<mujoco model="character">
  <option timestep="0.002" integrator="implicitfast"/>
  <compiler angle="radian"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3"/>
  </visual>
  <default>
    <geom contype="0" conaffinity="0" density="1000" rgba="0.8 0.6 0.5 0.25"/>
    <site rgba="0.9 0.5 0.4 0.3"/>
    <joint damping="2" armature="0.02" limited="true"/>
    <default class="arm">
      <joint damping="3" armature="0.02"/>
    </default>
    <default class="leg">
      <joint damping="8" armature="0.05"/>
    </default>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.3 0.4 0.5"
             width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>
  <worldbody>
    <light pos="1 -1 3" dir="-0.3 0.3 -1"/>
    <!-- visual floor only (not collidable: the character hangs on its bounce joint), at the
         lowest point of the feet's skin in the first frame -->
    <geom name="floor" type="plane" size="2 2 0.05" material="grid" pos="0 0 -0.095"/>
    <body name="torso" pos="0 0 1.05">
      <joint name="bounce" type="slide" axis="0 0 1" range="-0.1 0.1" damping="600"
             armature="0"/>
      <geom name="torso_geom" type="capsule" fromto="0 0 -0.17 0 0 0.22" size="0.12"/>
      <site name="flesh_chest" type="capsule" fromto="0 -0.06 0.14 0 0.06 0.14" size="0.12"/>
      <site name="flesh_shoulders" type="capsule" fromto="0 -0.16 0.25 0 0.16 0.25"
            size="0.065"/>
      <site name="flesh_abdomen" type="capsule" fromto="0 0 -0.08 0 0 0.06" size="0.115"/>
      <site name="flesh_pelvis" type="capsule" fromto="0 -0.06 -0.18 0 0.06 -0.18"
            size="0.11"/>
      <body name="head" pos="0 0 0.3">
        <geom name="head_geom" type="sphere" pos="0 0 0.16" size="0.095"/>
        <site name="flesh_neck" type="capsule" fromto="0 0 -0.04 0 0 0.08" size="0.05"/>
        <site name="flesh_head" type="sphere" pos="0.005 0 0.16" size="0.1"/>
      </body>
      <!-- right arm: pitch (+ forward), roll (+ outward), elbow (+ flexion) -->
      <body name="upper_arm_r" pos="0 -0.23 0.24">
        <joint name="shoulder_pitch_r" class="arm" type="hinge" axis="0 -1 0" range="-1.5 2.6"/>
        <joint name="shoulder_roll_r" class="arm" type="hinge" axis="-1 0 0" range="-0.6 2.0"/>
        <joint name="shoulder_yaw_r" class="arm" type="hinge" axis="0 0 1" range="-1.6 1.6"/>
        <geom name="upper_arm_r_geom" type="capsule" fromto="0 0 0 0 0 -0.27" size="0.045"/>
        <body name="forearm_r" pos="0 0 -0.27">
          <joint name="elbow_r" class="arm" type="hinge" axis="0 -1 0" range="0 2.6"/>
          <geom name="forearm_r_geom" type="capsule" fromto="0 0 0 0 0 -0.24" size="0.036"/>
          <body name="hand_r" pos="0 0 -0.25">
            <geom name="hand_r_geom" type="sphere" pos="0 0 -0.05" size="0.04"/>
            <site name="flesh_hand_r" type="capsule" fromto="0 0 -0.03 0 0 -0.07" size="0.042"/>
          </body>
        </body>
      </body>
      <!-- left arm: same conventions, mirrored -->
      <body name="upper_arm_l" pos="0 0.23 0.24">
        <joint name="shoulder_pitch_l" class="arm" type="hinge" axis="0 -1 0" range="-1.5 2.6"/>
        <joint name="shoulder_roll_l" class="arm" type="hinge" axis="1 0 0" range="-0.6 2.0"/>
        <joint name="shoulder_yaw_l" class="arm" type="hinge" axis="0 0 -1" range="-1.6 1.6"/>
        <geom name="upper_arm_l_geom" type="capsule" fromto="0 0 0 0 0 -0.27" size="0.045"/>
        <body name="forearm_l" pos="0 0 -0.27">
          <joint name="elbow_l" class="arm" type="hinge" axis="0 -1 0" range="0 2.6"/>
          <geom name="forearm_l_geom" type="capsule" fromto="0 0 0 0 0 -0.24" size="0.036"/>
          <body name="hand_l" pos="0 0 -0.25">
            <geom name="hand_l_geom" type="sphere" pos="0 0 -0.05" size="0.04"/>
            <site name="flesh_hand_l" type="capsule" fromto="0 0 -0.03 0 0 -0.07" size="0.042"/>
          </body>
        </body>
      </body>
      <!-- legs: hip pitch (+ forward), knee (+ flexion) -->
      <body name="thigh_r" pos="0 -0.1 -0.24">
        <joint name="hip_r" class="leg" type="hinge" axis="0 -1 0" range="-0.8 1.6"/>
        <geom name="thigh_r_geom" type="capsule" fromto="0 0 0 0 0 -0.42" size="0.065"/>
        <body name="shin_r" pos="0 0 -0.42">
          <joint name="knee_r" class="leg" type="hinge" axis="0 1 0" range="0 2.2"/>
          <geom name="shin_r_geom" type="capsule" fromto="0 0 0 0 0 -0.4" size="0.045"/>
          <site name="flesh_foot_r" type="capsule" fromto="0 0 -0.43 0.13 0 -0.45" size="0.035"/>
        </body>
      </body>
      <body name="thigh_l" pos="0 0.1 -0.24">
        <joint name="hip_l" class="leg" type="hinge" axis="0 -1 0" range="-0.8 1.6"/>
        <geom name="thigh_l_geom" type="capsule" fromto="0 0 0 0 0 -0.42" size="0.065"/>
        <body name="shin_l" pos="0 0 -0.42">
          <joint name="knee_l" class="leg" type="hinge" axis="0 1 0" range="0 2.2"/>
          <geom name="shin_l_geom" type="capsule" fromto="0 0 0 0 0 -0.4" size="0.045"/>
          <site name="flesh_foot_l" type="capsule" fromto="0 0 -0.43 0.13 0 -0.45" size="0.035"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="bounce" joint="bounce" kp="20000" ctrlrange="-0.1 0.1"/>
    <position name="shoulder_pitch_r" joint="shoulder_pitch_r" kp="150" ctrlrange="-1.5 2.6"/>
    <position name="shoulder_roll_r" joint="shoulder_roll_r" kp="150" ctrlrange="-0.6 2.0"/>
    <position name="shoulder_yaw_r" joint="shoulder_yaw_r" kp="80" ctrlrange="-1.6 1.6"/>
    <position name="elbow_r" joint="elbow_r" kp="80" ctrlrange="0 2.6"/>
    <position name="shoulder_pitch_l" joint="shoulder_pitch_l" kp="150" ctrlrange="-1.5 2.6"/>
    <position name="shoulder_roll_l" joint="shoulder_roll_l" kp="150" ctrlrange="-0.6 2.0"/>
    <position name="shoulder_yaw_l" joint="shoulder_yaw_l" kp="80" ctrlrange="-1.6 1.6"/>
    <position name="elbow_l" joint="elbow_l" kp="80" ctrlrange="0 2.6"/>
    <position name="hip_r" joint="hip_r" kp="600" ctrlrange="-0.8 1.6"/>
    <position name="knee_r" joint="knee_r" kp="400" ctrlrange="0 2.2"/>
    <position name="hip_l" joint="hip_l" kp="600" ctrlrange="-0.8 1.6"/>
    <position name="knee_l" joint="knee_l" kp="400" ctrlrange="0 2.2"/>
  </actuator>
</mujoco>
