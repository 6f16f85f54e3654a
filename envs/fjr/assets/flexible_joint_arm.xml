<!--
  Flexible-joint arm for ctrlgym/FlexibleJointArm-v0 (Spong's reduced model,
  Spong 1987; docs/theory.md (52)-(56)). Units: m, kg, s, rad, N.

  This file holds everything but the chain, which
  ctrlgym.envs.fjr.model.build_fjr_xml() appends to the body "base" from the
  env's keyword arguments. Per joint i:

    body "rotor{i}"  hinge "theta{i}" (motor angle after the gear), armature = B_i
                     [kg m^2]; the motor actuator "motor{i}" (gear 1, N m) acts
                     on it. The body itself is massless up to 1e-9 kg and
                     1e-9 kg m^2 (MuJoCo needs a positive mass for a moving
                     body), so its kinetic energy is 1/2 B_i theta_dot_i^2 only.
      body "link{i}" hinge "phi{i}" (joint deflection), stiffness = K_i
                     [N m/rad]: the joint torque is tau_j = K (theta - q)
                     = -K phi; a uniform rod of length l_i and mass m_i.
    link angle q_i = theta_i + phi_i (relative to the previous link).

  The arm moves in a vertical plane: joints about world z, gravity -9.81 m/s^2
  along world y (y up), as the vertical variant of the planar arm.
-->
<mujoco model="flexible_joint_arm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="RK4" gravity="0 -9.81 0">
    <!-- energy: MuJoCo computes kinetic and potential (gravity + springs) -->
    <flag contact="disable" energy="enable"/>
  </option>
  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.5 0.5 0.5" diffuse="0.5 0.5 0.5"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.93 0.93 0.93"
             rgb2="0.85 0.85 0.85" width="300" height="300"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
    <material name="link" rgba="0.20 0.45 0.80 0.9"/>
    <material name="rotor" rgba="0.95 0.55 0.10 1"/>
    <material name="mark" rgba="0.10 0.10 0.10 1"/>
    <material name="target" rgba="0.90 0.15 0.15 0.35"/>
  </asset>
  <default>
    <default class="rotor">
      <joint type="hinge" axis="0 0 1" damping="0" frictionloss="0"/>
      <geom type="cylinder" size="0.06 0.01" material="rotor" contype="0"
            conaffinity="0" mass="0" group="1"/>
    </default>
    <default class="link">
      <joint type="hinge" axis="0 0 1" damping="0" springref="0"/>
      <geom type="capsule" size="0.025" material="link" contype="0"
            conaffinity="0" mass="0" group="1"/>
    </default>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" pos="0 0 -0.2"
          material="grid" contype="0" conaffinity="0"/>
    <camera name="front" pos="0 0 3" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <body name="base">
      <geom name="base" type="box" size="0.05 0.05 0.05" material="mark"
            pos="0 0 -0.06" contype="0" conaffinity="0" mass="0"/>
    </body>
  </worldbody>
</mujoco>
