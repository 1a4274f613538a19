<!--
  Rabbit: planar five-link biped (torso, two thighs, two shins), four actuated joints.
  Written for lmpc-jax from the published figures of Chevallereau et al. 2003,
  "RABBIT: a testbed for advanced control theory" (also Westervelt, Grizzle et al.,
  "Feedback Control of Dynamic Bipedal Robot Locomotion"):

    link   length  mass    inertia about COM   COM from proximal joint
    torso  0.63 m  12 kg   1.33 kg m^2         0.24 m above the hip
    thigh  0.40 m  6.8 kg  0.47 kg m^2         0.11 m below the hip
    shin   0.40 m  3.2 kg  0.20 kg m^2         0.24 m below the knee

  Transmission: gear ratio 50, rotor inertia 3.32e-4 kg m^2, so each joint carries a
  reflected armature of 50^2 * 3.32e-4 = 0.83 kg m^2.

  Planar root: slide x (forward), slide z (up), hinge about y (torso pitch; positive leans
  the torso forward). Hip and knee angles are positive when they swing the distal link
  backwards (flexed knee = positive). Point feet: spheres of 2 cm radius, the only geoms
  that collide with the support patches; the terrain is added by lmpc_jax.terrain. With the
  real-geometry terrain (lmpc_jax.world.terrain_window) every geom collides: the shin capsule
  ends 2.5 cm above the foot's centre, its cap no lower than that centre, so the foot sphere
  is the lowest point of the leg (a shin ending at the centre, radius 2.5 cm > 2 cm, stood
  the robot on its shins 5 mm above its feet).

  Actuators are the joint PD law of the controller, tau = kp (q* - q) - kd qdot, clipped:
  kp 2000 N m/rad, kd 110 N m s/rad (about critical damping of the stiffest joint with its
  armature), ctrl = joint target q* (rad). Torque limit 150 N m at the joint: RABBIT's
  motors (RS420J) give about 1.5-3 N m continuous / peak through the 50:1 gear, i.e. roughly
  75-150 N m at the joint; we use the peak value, the figure of the quick prototype that walked.
-->
<mujoco model="rabbit">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="pyramidal">
    <flag eulerdamp="disable"/>
  </option>
  <size memory="2M"/>

  <default>
    <joint damping="0.0" armature="0.83"/>
    <geom contype="0" conaffinity="0" rgba="0.55 0.6 0.7 1"/>
    <general gaintype="fixed" biastype="affine" gainprm="2000" biasprm="0 -2000 -110"
             forcelimited="true" forcerange="-150 150" ctrllimited="false"/>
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
    <body name="torso" pos="0 0 0">
      <joint name="root_x" type="slide" axis="1 0 0" armature="0"/>
      <joint name="root_z" type="slide" axis="0 0 1" armature="0"/>
      <joint name="root_pitch" type="hinge" axis="0 1 0" armature="0"/>
      <inertial pos="0 0 0.24" mass="12" diaginertia="1.33 1.33 0.05"/>
      <geom name="torso" type="capsule" fromto="0 0 0 0 0 0.63" size="0.05"/>
      <site name="hip" pos="0 0 0" size="0.01"/>
      <camera name="track" mode="trackcom" pos="0 -3.5 0.4" xyaxes="1 0 0 0 0.1 1"/>

      <body name="left_thigh" pos="0 0 0">
        <joint name="left_hip" type="hinge" axis="0 1 0" range="-1.6 1.6"/>
        <inertial pos="0 0 -0.11" mass="6.8" diaginertia="0.47 0.47 0.02"/>
        <geom name="left_thigh" type="capsule" fromto="0 0 0 0 0 -0.4" size="0.035"/>
        <body name="left_shin" pos="0 0 -0.4">
          <joint name="left_knee" type="hinge" axis="0 1 0" range="0 2.6"/>
          <inertial pos="0 0 -0.24" mass="3.2" diaginertia="0.2 0.2 0.01"/>
          <geom name="left_shin" type="capsule" fromto="0 0 0 0 0 -0.375" size="0.025"/>
          <geom name="left_foot" type="sphere" pos="0 0 -0.4" size="0.02" mass="0"
                contype="2" conaffinity="0" condim="3" friction="1 0.005 0.0001"
                rgba="0.2 0.2 0.2 1"/>
          <site name="left_foot" pos="0 0 -0.4" size="0.01"/>
        </body>
      </body>

      <body name="right_thigh" pos="0 0 0">
        <joint name="right_hip" type="hinge" axis="0 1 0" range="-1.6 1.6"/>
        <inertial pos="0 0 -0.11" mass="6.8" diaginertia="0.47 0.47 0.02"/>
        <geom name="right_thigh" type="capsule" fromto="0 0 0 0 0 -0.4" size="0.035"
              rgba="0.7 0.45 0.35 1"/>
        <body name="right_shin" pos="0 0 -0.4">
          <joint name="right_knee" type="hinge" axis="0 1 0" range="0 2.6"/>
          <inertial pos="0 0 -0.24" mass="3.2" diaginertia="0.2 0.2 0.01"/>
          <geom name="right_shin" type="capsule" fromto="0 0 0 0 0 -0.375" size="0.025"
                rgba="0.7 0.45 0.35 1"/>
          <geom name="right_foot" type="sphere" pos="0 0 -0.4" size="0.02" mass="0"
                contype="4" conaffinity="0" condim="3" friction="1 0.005 0.0001"
                rgba="0.2 0.2 0.2 1"/>
          <site name="right_foot" pos="0 0 -0.4" size="0.01"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="left_hip" joint="left_hip"/>
    <general name="left_knee" joint="left_knee"/>
    <general name="right_hip" joint="right_hip"/>
    <general name="right_knee" joint="right_knee"/>
  </actuator>
</mujoco>
