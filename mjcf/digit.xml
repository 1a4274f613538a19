<!--
  Digit-like 3D biped for lmpc-jax. A Digit-LIKE model written for this project from
  published figures (see /docs/digit.md); it is NOT Agility Robotics' model and copies no
  part of any existing Digit model.

  Figures used (Digit v3, published): total about 48 kg, upper body (torso + arms) about
  22 kg, each leg about 13 kg; per-leg masses hip-roll 0.92, hip-yaw 0.82, hip-pitch 6.24,
  knee 1.23, shin 0.90, tarsus 1.32, toe 0.53 kg (+ rods); hip lateral offset +-0.091 m;
  hip-pitch to knee 0.12, knee to shin 0.077, shin to tarsus 0.435, tarsus to toe 0.41 m;
  foot 0.24 x 0.08 m; joint ranges (deg) hip roll +-60, hip yaw +-40, hip pitch -60..90,
  toe pitch -44..34, toe roll -37..33; torque limits (N m) hip roll 120, hip yaw 79,
  hip pitch 217, knee 231, toe motors 42.

  Simplifications (what makes it "Digit-like"):
  - Floating base (free joint) on the pelvis/torso body, named "torso" (pushes act on it).
  - The three hip axes (roll about x, yaw about z, pitch about y) meet at one hip point,
    0.091 m to each side of the pelvis origin; the pelvis origin is at hip height.
  - The knee / shin / tarsus chain with its four-bar and leaf spring is replaced by a 2R leg
    with a directly actuated "knee" at the tarsus joint: upper segment hip -> tarsus joint
    0.60 m (0.12 + 0.077 + 0.435 m along the bent chain), lower segment (tarsus) 0.41 m. The
    upper segment carries the hip-pitch, knee and shin masses; the lower one the tarsus.
    The knee's range (0..2.2 rad of flexion) stands for the combined knee and tarsus travel.
  - The passive shin spring (about 6000 N m/rad) and heel spring (about 4375 N m/rad, +-6 deg)
    are OMITTED (the leg is rigid there): at 2 ms steps their ~50 Hz modes would need a much
    smaller timestep, and they add four DOFs; see docs/digit.md.
  - The toe pitch / toe roll four-bar drives are replaced by directly actuated ankle pitch
    and ankle roll joints (42 N m each, the toe motors' figure).
  - Arms (about 3.6 kg each) are welded to the torso at fixed angles (no joints).
  - Primitive geometry only; the only colliding geoms are the two box feet
    (0.24 x 0.08 x 0.03 m), each against its own support patch (mocap plane).

  Joint sign convention (as in lmpc_jax.kinematics): hip pitch and knee angles are positive
  when they swing the distal link backwards (flexed knee > 0); roll about +x, yaw about +z.
  Actuators are the joint PD law tau = clip(kp (q* - q) - kd qdot), ctrl = q* (rad).
  The PD gains are stiffer than the public simulators' figures (kp 80..140), as for Rabbit:
  our gait is kinematic (the ellipse must be tracked), there are no motor models.
  The ankle gains are scaled down per control step to 7.5 % around touchdown by the
  controller (RobotSpec.actuator_gain_scale).
-->
<mujoco model="digit_like">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="pyramidal" iterations="4"
          ls_iterations="8">
    <flag eulerdamp="disable"/>
  </option>
  <size memory="4M"/>

  <default>
    <joint damping="0.5" armature="0.1"/>
    <geom contype="0" conaffinity="0" rgba="0.45 0.5 0.6 1"/>
    <default class="hip_roll">
      <general gaintype="fixed" biastype="affine" gainprm="1500" biasprm="0 -1500 -80"
               forcelimited="true" forcerange="-120 120"/>
    </default>
    <default class="hip_yaw">
      <general gaintype="fixed" biastype="affine" gainprm="600" biasprm="0 -600 -40"
               forcelimited="true" forcerange="-79 79"/>
    </default>
    <default class="hip_pitch">
      <general gaintype="fixed" biastype="affine" gainprm="1500" biasprm="0 -1500 -80"
               forcelimited="true" forcerange="-217 217"/>
    </default>
    <default class="knee">
      <general gaintype="fixed" biastype="affine" gainprm="1500" biasprm="0 -1500 -60"
               forcelimited="true" forcerange="-231 231"/>
    </default>
    <default class="ankle">
      <general gaintype="fixed" biastype="affine" gainprm="600" biasprm="0 -600 -12"
               forcelimited="true" forcerange="-42 42"/>
    </default>
    <default class="foot">
      <geom type="box" size="0.12 0.04 0.015" condim="3" friction="1 0.005 0.0001"
            rgba="0.2 0.2 0.2 1"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 -2 4" dir="0 0.4 -1" directional="true"/>
    <!-- Support patches: one plane per foot, moved onto the track's tangent plane under
         that foot every physics substep (lmpc_jax.terrain); each collides with its foot only. -->
    <body name="left_patch" mocap="true">
      <geom name="left_patch" type="plane" size="0 0 1" contype="0" conaffinity="2" group="3"
            friction="1 0.005 0.0001" rgba="0 0 0 0"/>
    </body>
    <body name="right_patch" mocap="true">
      <geom name="right_patch" type="plane" size="0 0 1" contype="0" conaffinity="4" group="3"
            friction="1 0.005 0.0001" rgba="0 0 0 0"/>
    </body>

    <body name="torso" pos="0 0 0.93">
      <freejoint name="root"/>
      <!-- pelvis + torso, 15 kg, COM above the hips -->
      <inertial pos="0 0 0.18" mass="15" diaginertia="0.40 0.32 0.18"/>
      <geom name="pelvis" type="box" size="0.07 0.13 0.05" pos="0 0 0.03"/>
      <geom name="chest" type="box" size="0.09 0.12 0.16" pos="0 0 0.25"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
      <camera name="track" mode="trackcom" pos="0 -3.5 0.3" xyaxes="1 0 0 0 0.1 1"/>
      <!-- arms, welded at fixed angles (the paper holds them fixed) -->
      <body name="left_arm" pos="0 0.17 0.36">
        <inertial pos="0.03 0.04 -0.20" mass="3.6" diaginertia="0.05 0.05 0.004"/>
        <geom name="left_upper_arm" type="capsule" fromto="0 0 0 0 0.06 -0.26" size="0.03"/>
        <geom name="left_forearm" type="capsule" fromto="0 0.06 -0.26 0.2 0.06 -0.32"
              size="0.025"/>
      </body>
      <body name="right_arm" pos="0 -0.17 0.36">
        <inertial pos="0.03 -0.04 -0.20" mass="3.6" diaginertia="0.05 0.05 0.004"/>
        <geom name="right_upper_arm" type="capsule" fromto="0 0 0 0 -0.06 -0.26" size="0.03"/>
        <geom name="right_forearm" type="capsule" fromto="0 -0.06 -0.26 0.2 -0.06 -0.32"
              size="0.025"/>
      </body>

      <!-- left leg -->
      <body name="left_hip_roll" pos="0 0.091 0">
        <joint name="left_hip_roll" type="hinge" axis="1 0 0" range="-1.047 1.047"/>
        <inertial pos="0 0 0" mass="0.92" diaginertia="0.002 0.002 0.002"/>
        <body name="left_hip_yaw">
          <joint name="left_hip_yaw" type="hinge" axis="0 0 1" range="-0.698 0.698"/>
          <inertial pos="0 0 0" mass="0.82" diaginertia="0.002 0.002 0.002"/>
          <body name="left_thigh">
            <joint name="left_hip_pitch" type="hinge" axis="0 1 0" range="-1.571 1.047"/>
            <inertial pos="0 0 -0.14" mass="8.87" diaginertia="0.16 0.16 0.02"/>
            <geom name="left_thigh" type="capsule" fromto="0 0 0 0 0 -0.60" size="0.04"/>
            <body name="left_tarsus" pos="0 0 -0.60">
              <joint name="left_knee" type="hinge" axis="0 1 0" range="-0.05 2.2"/>
              <inertial pos="0 0 -0.18" mass="1.82" diaginertia="0.03 0.03 0.002"/>
              <geom name="left_tarsus" type="capsule" fromto="0 0 0 0 0 -0.41" size="0.025"/>
              <body name="left_ankle" pos="0 0 -0.41">
                <joint name="left_ankle_pitch" type="hinge" axis="0 1 0" range="-0.768 0.593"
                       armature="0.02"/>
                <inertial pos="0 0 0" mass="0.05" diaginertia="0.0002 0.0002 0.0002"/>
                <body name="left_foot">
                  <joint name="left_ankle_roll" type="hinge" axis="1 0 0" range="-0.646 0.576"
                         armature="0.02"/>
                  <inertial pos="0.02 0 -0.035" mass="0.53" diaginertia="0.001 0.003 0.003"/>
                  <geom name="left_foot" class="foot" pos="0.02 0 -0.035" contype="2"/>
                  <site name="left_foot" pos="0.02 0 -0.05" size="0.01"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- right leg -->
      <body name="right_hip_roll" pos="0 -0.091 0">
        <joint name="right_hip_roll" type="hinge" axis="1 0 0" range="-1.047 1.047"/>
        <inertial pos="0 0 0" mass="0.92" diaginertia="0.002 0.002 0.002"/>
        <body name="right_hip_yaw">
          <joint name="right_hip_yaw" type="hinge" axis="0 0 1" range="-0.698 0.698"/>
          <inertial pos="0 0 0" mass="0.82" diaginertia="0.002 0.002 0.002"/>
          <body name="right_thigh">
            <joint name="right_hip_pitch" type="hinge" axis="0 1 0" range="-1.571 1.047"/>
            <inertial pos="0 0 -0.14" mass="8.87" diaginertia="0.16 0.16 0.02"/>
            <geom name="right_thigh" type="capsule" fromto="0 0 0 0 0 -0.60" size="0.04"
                  rgba="0.7 0.45 0.35 1"/>
            <body name="right_tarsus" pos="0 0 -0.60">
              <joint name="right_knee" type="hinge" axis="0 1 0" range="-0.05 2.2"/>
              <inertial pos="0 0 -0.18" mass="1.82" diaginertia="0.03 0.03 0.002"/>
              <geom name="right_tarsus" type="capsule" fromto="0 0 0 0 0 -0.41" size="0.025"
                    rgba="0.7 0.45 0.35 1"/>
              <body name="right_ankle" pos="0 0 -0.41">
                <joint name="right_ankle_pitch" type="hinge" axis="0 1 0" range="-0.768 0.593"
                       armature="0.02"/>
                <inertial pos="0 0 0" mass="0.05" diaginertia="0.0002 0.0002 0.0002"/>
                <body name="right_foot">
                  <joint name="right_ankle_roll" type="hinge" axis="1 0 0"
                         range="-0.576 0.646" armature="0.02"/>
                  <inertial pos="0.02 0 -0.035" mass="0.53" diaginertia="0.001 0.003 0.003"/>
                  <geom name="right_foot" class="foot" pos="0.02 0 -0.035" contype="4"/>
                  <site name="right_foot" pos="0.02 0 -0.05" size="0.01"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="left_hip_roll" joint="left_hip_roll" class="hip_roll"/>
    <general name="left_hip_yaw" joint="left_hip_yaw" class="hip_yaw"/>
    <general name="left_hip_pitch" joint="left_hip_pitch" class="hip_pitch"/>
    <general name="left_knee" joint="left_knee" class="knee"/>
    <general name="left_ankle_pitch" joint="left_ankle_pitch" class="ankle"/>
    <general name="left_ankle_roll" joint="left_ankle_roll" class="ankle"/>
    <general name="right_hip_roll" joint="right_hip_roll" class="hip_roll"/>
    <general name="right_hip_yaw" joint="right_hip_yaw" class="hip_yaw"/>
    <general name="right_hip_pitch" joint="right_hip_pitch" class="hip_pitch"/>
    <general name="right_knee" joint="right_knee" class="knee"/>
    <general name="right_ankle_pitch" joint="right_ankle_pitch" class="ankle"/>
    <general name="right_ankle_roll" joint="right_ankle_roll" class="ankle"/>
  </actuator>
</mujoco>
