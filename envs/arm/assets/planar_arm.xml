<!--
  Planar serial arm for ctrlgym/RedundantArm-v0.  Units: m, kg, s, rad, N.

  This file holds everything about the arm except the kinematic chain, which
  ctrlgym.envs.arm.model.build_arm_xml() appends to the body "base" from the
  env's keyword arguments (number of links, link lengths and masses). Each
  link i is a body "link{i}" rotating about the world z axis on hinge "q{i}",
  a uniform rod of length l_i and mass m_i along its local x axis with an
  explicit <inertial> (centre of mass l_i/2, I_zz = m_i l_i^2 / 12), so the
  closed-form rigid-body model and MuJoCo agree exactly. The end-effector
  is the site "ee" at the tip of the last link.

  Horizontal plane by default (gravity 0). With gravity on, the builder sets
  gravity to (0, -9.81, 0): the arm's plane is then vertical, world y up.
-->
<mujoco model="planar_arm">
  <compiler angle="radian" autolimits="true"/>
  <!-- 1 kHz physics with RK4 (the default sim_dt, docs/theory.md §1). No contacts: the
       links pass over each other (a planar arm drawn in one plane). -->
  <option timestep="0.001" integrator="RK4" gravity="0 0 0">
    <flag contact="disable"/>
  </option>
  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.5 0.5 0.5" diffuse="0.5 0.5 0.5"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.93 0.93 0.93"
             rgb2="0.85 0.85 0.85" width="300" height="300"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
    <material name="link" rgba="0.20 0.45 0.80 1"/>
    <material name="joint" rgba="0.15 0.15 0.15 1"/>
    <material name="target" rgba="0.90 0.15 0.15 0.8"/>
  </asset>
  <default>
    <default class="link">
      <joint type="hinge" axis="0 0 1" damping="0" armature="0" frictionloss="0"/>
      <!-- visual only: mass comes from each link's <inertial> -->
      <geom type="capsule" size="0.05" material="link" contype="0"
            conaffinity="0" mass="0" group="1"/>
    </default>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" pos="0 0 -0.2"
          material="grid" contype="0" conaffinity="0"/>
    <!-- target line x = x_target; the builder moves it to the env's target -->
    <geom name="target_line" type="box" size="0.012 5 0.002" pos="1.5 0 -0.15"
          material="target" contype="0" conaffinity="0" mass="0"/>
    <!-- target point for task "xy"; hidden (alpha 0) for task "x" -->
    <site name="target_point" type="sphere" size="0.07" pos="1.5 0 0"
          rgba="0.9 0.15 0.15 0"/>
    <!-- top view of the arm's plane; the builder sets its height to frame
         the arm's full reach -->
    <camera name="top" pos="0 0 9" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <body name="base">
      <geom name="base" type="cylinder" size="0.12 0.05" material="joint"
            contype="0" conaffinity="0" mass="0"/>
    </body>
  </worldbody>
</mujoco>
