<!--
  amprl humanoid: the DeepMimic humanoid3d skeleton (15 bodies, 34 DoF) as a MuJoCo model.

  Written for amprl from the published skeleton facts (body offsets, shapes, masses, torque limits and
  PD gains of DeepMimic's humanoid3d character and humanoid3d_rot_ctrl controller; joint ranges of the
  AMP humanoid). Z up, the character faces +x, its right side is -y.

  Spherical joints are three hinges about the body-local x, y, z axes declared in that order, so a
  joint's rotation is R = Rx(a) Ry(b) Rz(c) (intrinsic x-y-z Euler angles). Knees and elbows are one
  hinge about +y. Every joint has a `position` actuator: its ctrl is the PD target angle (rad), kp/kv
  are DeepMimic's Kp/Kd, and the torque is clipped to DeepMimic's TorqueLim by forcerange.
  The timestep is 1/240 s with the implicitfast integrator (actuator damping implicit). At 1/120 s the
  stiff PD gains made random-action rollouts blow up (mjWARN_BADQACC) a few times per 10k steps.
  Character geoms collide with the world (conaffinity 1) but not with each other.
-->
<mujoco model="amprl_humanoid">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.004166666666666667" integrator="implicitfast"/>

  <default>
    <joint type="hinge" damping="0" stiffness="0" limited="true" armature="0.02"/>
    <geom contype="1" conaffinity="0" condim="3" friction="1.0 0.05 0.05" rgba="0.47 0.55 0.69 1"/>
    <position inheritrange="1" forcelimited="true"/>
  </default>

  <visual>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
    <global offwidth="1280" offheight="720"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.85" rgb2="0.1 0.12 0.16" width="256" height="1536"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.32 0.34 0.38" rgb2="0.22 0.24 0.28"
             width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 1" material="grid" contype="0" conaffinity="1"/>

    <body name="pelvis" pos="0 0 0.9">
      <freejoint name="root"/>
      <camera name="track" mode="trackcom" pos="0 -4 1.2" xyaxes="1 0 0 0 0.3 1"/>
      <geom name="pelvis" type="sphere" size="0.09" pos="0 0 0.07" mass="6.0"/>

      <body name="torso" pos="0 0 0.236151">
        <joint name="abdomen_x" axis="1 0 0" range="-60 60" armature="0.025"/>
        <joint name="abdomen_y" axis="0 1 0" range="-60 90" armature="0.025"/>
        <joint name="abdomen_z" axis="0 0 1" range="-50 50" armature="0.025"/>
        <geom name="torso" type="sphere" size="0.11" pos="0 0 0.12" mass="14.0"/>

        <body name="head" pos="0 0 0.223894">
          <joint name="neck_x" axis="1 0 0" range="-50 50" armature="0.017"/>
          <joint name="neck_y" axis="0 1 0" range="-40 60" armature="0.017"/>
          <joint name="neck_z" axis="0 0 1" range="-45 45" armature="0.017"/>
          <geom name="head" type="sphere" size="0.1025" pos="0 0 0.175" mass="2.0"/>
        </body>

        <body name="right_upper_arm" pos="-0.02405 -0.18311 0.2435">
          <joint name="right_shoulder_x" axis="1 0 0" range="-180 45"/>
          <joint name="right_shoulder_y" axis="0 1 0" range="-180 60"/>
          <joint name="right_shoulder_z" axis="0 0 1" range="-90 90"/>
          <geom name="right_upper_arm" type="capsule" size="0.045" fromto="0 0 -0.05 0 0 -0.23" mass="1.5"/>
          <body name="right_lower_arm" pos="0 0 -0.274788">
            <joint name="right_elbow" axis="0 1 0" range="-160 0" armature="0.015"/>
            <geom name="right_lower_arm" type="capsule" size="0.04" fromto="0 0 -0.0525 0 0 -0.1875" mass="1.0"/>
            <body name="right_hand" pos="0 0 -0.258947">
              <geom name="right_hand" type="sphere" size="0.04" mass="0.5"/>
            </body>
          </body>
        </body>

        <body name="left_upper_arm" pos="-0.02405 0.18311 0.2435">
          <joint name="left_shoulder_x" axis="1 0 0" range="-45 180"/>
          <joint name="left_shoulder_y" axis="0 1 0" range="-180 60"/>
          <joint name="left_shoulder_z" axis="0 0 1" range="-90 90"/>
          <geom name="left_upper_arm" type="capsule" size="0.045" fromto="0 0 -0.05 0 0 -0.23" mass="1.5"/>
          <body name="left_lower_arm" pos="0 0 -0.274788">
            <joint name="left_elbow" axis="0 1 0" range="-160 0" armature="0.015"/>
            <geom name="left_lower_arm" type="capsule" size="0.04" fromto="0 0 -0.0525 0 0 -0.1875" mass="1.0"/>
            <body name="left_hand" pos="0 0 -0.258947">
              <geom name="left_hand" type="sphere" size="0.04" mass="0.5"/>
            </body>
          </body>
        </body>
      </body>

      <body name="right_thigh" pos="0 -0.084887 0">
        <joint name="right_hip_x" axis="1 0 0" range="-60 15"/>
        <joint name="right_hip_y" axis="0 1 0" range="-140 60"/>
        <joint name="right_hip_z" axis="0 0 1" range="-60 35"/>
        <geom name="right_thigh" type="capsule" size="0.055" fromto="0 0 -0.06 0 0 -0.36" mass="4.5"/>
        <body name="right_shin" pos="0 0 -0.421546">
          <joint name="right_knee" axis="0 1 0" range="0 160"/>
          <geom name="right_shin" type="capsule" size="0.05" fromto="0 0 -0.045 0 0 -0.355" mass="3.0"/>
          <body name="right_foot" pos="0 0 -0.40987">
            <joint name="right_ankle_x" axis="1 0 0" range="-30 30" armature="0.01"/>
            <joint name="right_ankle_y" axis="0 1 0" range="-55 55" armature="0.01"/>
            <joint name="right_ankle_z" axis="0 0 1" range="-40 40" armature="0.01"/>
            <geom name="right_foot" type="box" size="0.0885 0.045 0.0275" pos="0.045 0 -0.0225" mass="1.0"/>
          </body>
        </body>
      </body>

      <body name="left_thigh" pos="0 0.084887 0">
        <joint name="left_hip_x" axis="1 0 0" range="-15 60"/>
        <joint name="left_hip_y" axis="0 1 0" range="-140 60"/>
        <joint name="left_hip_z" axis="0 0 1" range="-35 60"/>
        <geom name="left_thigh" type="capsule" size="0.055" fromto="0 0 -0.06 0 0 -0.36" mass="4.5"/>
        <body name="left_shin" pos="0 0 -0.421546">
          <joint name="left_knee" axis="0 1 0" range="0 160"/>
          <geom name="left_shin" type="capsule" size="0.05" fromto="0 0 -0.045 0 0 -0.355" mass="3.0"/>
          <body name="left_foot" pos="0 0 -0.40987">
            <joint name="left_ankle_x" axis="1 0 0" range="-30 30" armature="0.01"/>
            <joint name="left_ankle_y" axis="0 1 0" range="-55 55" armature="0.01"/>
            <joint name="left_ankle_z" axis="0 0 1" range="-40 40" armature="0.01"/>
            <geom name="left_foot" type="box" size="0.0885 0.045 0.0275" pos="0.045 0 -0.0225" mass="1.0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- PD gains (kp/kv) = DeepMimic humanoid3d_rot_ctrl Kp/Kd; forcerange = humanoid3d TorqueLim (N·m). -->
  <actuator>
    <position name="abdomen_x" joint="abdomen_x" kp="1000" kv="100" forcerange="-200 200"/>
    <position name="abdomen_y" joint="abdomen_y" kp="1000" kv="100" forcerange="-200 200"/>
    <position name="abdomen_z" joint="abdomen_z" kp="1000" kv="100" forcerange="-200 200"/>
    <position name="neck_x" joint="neck_x" kp="100" kv="10" forcerange="-50 50"/>
    <position name="neck_y" joint="neck_y" kp="100" kv="10" forcerange="-50 50"/>
    <position name="neck_z" joint="neck_z" kp="100" kv="10" forcerange="-50 50"/>
    <position name="right_shoulder_x" joint="right_shoulder_x" kp="400" kv="40" forcerange="-100 100"/>
    <position name="right_shoulder_y" joint="right_shoulder_y" kp="400" kv="40" forcerange="-100 100"/>
    <position name="right_shoulder_z" joint="right_shoulder_z" kp="400" kv="40" forcerange="-100 100"/>
    <position name="right_elbow" joint="right_elbow" kp="300" kv="30" forcerange="-60 60"/>
    <position name="left_shoulder_x" joint="left_shoulder_x" kp="400" kv="40" forcerange="-100 100"/>
    <position name="left_shoulder_y" joint="left_shoulder_y" kp="400" kv="40" forcerange="-100 100"/>
    <position name="left_shoulder_z" joint="left_shoulder_z" kp="400" kv="40" forcerange="-100 100"/>
    <position name="left_elbow" joint="left_elbow" kp="300" kv="30" forcerange="-60 60"/>
    <position name="right_hip_x" joint="right_hip_x" kp="500" kv="50" forcerange="-200 200"/>
    <position name="right_hip_y" joint="right_hip_y" kp="500" kv="50" forcerange="-200 200"/>
    <position name="right_hip_z" joint="right_hip_z" kp="500" kv="50" forcerange="-200 200"/>
    <position name="right_knee" joint="right_knee" kp="500" kv="50" forcerange="-150 150"/>
    <position name="right_ankle_x" joint="right_ankle_x" kp="400" kv="40" forcerange="-90 90"/>
    <position name="right_ankle_y" joint="right_ankle_y" kp="400" kv="40" forcerange="-90 90"/>
    <position name="right_ankle_z" joint="right_ankle_z" kp="400" kv="40" forcerange="-90 90"/>
    <position name="left_hip_x" joint="left_hip_x" kp="500" kv="50" forcerange="-200 200"/>
    <position name="left_hip_y" joint="left_hip_y" kp="500" kv="50" forcerange="-200 200"/>
    <position name="left_hip_z" joint="left_hip_z" kp="500" kv="50" forcerange="-200 200"/>
    <position name="left_knee" joint="left_knee" kp="500" kv="50" forcerange="-150 150"/>
    <position name="left_ankle_x" joint="left_ankle_x" kp="400" kv="40" forcerange="-90 90"/>
    <position name="left_ankle_y" joint="left_ankle_y" kp="400" kv="40" forcerange="-90 90"/>
    <position name="left_ankle_z" joint="left_ankle_z" kp="400" kv="40" forcerange="-90 90"/>
  </actuator>
</mujoco>
