<!--
  Quadrotor of ctrlgym/Quadrotor-v0. Units: m, kg, s, rad, N.

  Vehicle: Lee, Leok & McClamroch, "Geometric tracking control of a quadrotor
  UAV on SE(3)", CDC 2010, Sec. V: m = 4.34 kg, J = diag(0.0820, 0.0845,
  0.1377) kg m^2, arm length d = 0.315 m, c_tf = 8.004e-4 m (reaction torque
  per newton of thrust). These numbers are stated here only; the env and the
  controllers read them from the compiled model.

  Frames (see ctrlgym.envs.multirotor.quadrotor): this file is in MuJoCo's z-up world
  and a body frame x forward, y left, z up. Lee's frame (the env's) has e3
  down and a body frame b1 forward, b2 right, b3 down; both are related by
  P = diag(1, -1, -1) (docs/theory.md (93)). Rotor i (i = 1..4) sits on +b1,
  +b2, -b1, -b2 of Lee's body frame, i.e. at (d, 0), (0, -d), (-d, 0), (0, d)
  here. Each actuator "thrust{i}" applies f_i [N] along the body z axis
  (up, = -b3) at its rotor site, plus the rotor's reaction torque about
  Lee's b3, M3 = (-1)^i c_tf f_i (-c, +c, -c, +c for rotors 1..4, the
  allocation docs/theory.md (94)),
  which is +c, -c, +c, -c about this file's z axis (gear[5]).
-->
<mujoco model="quadrotor">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81"/>
  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.5 0.5 0.5" diffuse="0.5 0.5 0.5"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.93 0.93 0.93"
             rgb2="0.80 0.80 0.80" width="300" height="300"/>
    <material name="grid" texture="grid" texrepeat="20 20"/>
    <material name="hull" rgba="0.2 0.2 0.25 1"/>
    <material name="arm" rgba="0.35 0.35 0.4 1"/>
    <material name="front" rgba="0.9 0.2 0.15 0.8"/>
    <material name="rotor" rgba="0.2 0.45 0.8 0.7"/>
  </asset>
  <worldbody>
    <!-- no shadow map: it made each software-rendered (EGL/llvmpipe) frame 3.4x slower -->
    <light pos="0 0 6" dir="0 0 -1" diffuse="0.6 0.6 0.6" castshadow="false"/>
    <!-- the origin of Lee's frame is 2 m above the floor (the builder sets the height) -->
    <geom name="floor" type="plane" pos="0 0 -2" size="30 30 0.1" material="grid"/>
    <body name="quad" pos="0 0 0">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="4.34" diaginertia="0.0820 0.0845 0.1377"/>
      <!-- collision hull (touches the floor: ends the episode) -->
      <geom name="hull" type="box" size="0.08 0.08 0.035" material="hull" mass="0"/>
      <geom name="arm13" type="capsule" fromto="-0.315 0 0 0.315 0 0" size="0.012"
            material="arm" mass="0" contype="0" conaffinity="0"/>
      <geom name="arm24" type="capsule" fromto="0 -0.315 0 0 0.315 0" size="0.012"
            material="arm" mass="0" contype="0" conaffinity="0"/>
      <geom name="rotor1" type="cylinder" pos="0.315 0 0.025" size="0.12 0.004"
            material="front" mass="0" contype="0" conaffinity="0"/>
      <geom name="rotor2" type="cylinder" pos="0 -0.315 0.025" size="0.12 0.004"
            material="rotor" mass="0" contype="0" conaffinity="0"/>
      <geom name="rotor3" type="cylinder" pos="-0.315 0 0.025" size="0.12 0.004"
            material="rotor" mass="0" contype="0" conaffinity="0"/>
      <geom name="rotor4" type="cylinder" pos="0 0.315 0.025" size="0.12 0.004"
            material="rotor" mass="0" contype="0" conaffinity="0"/>
      <site name="rotor1" pos="0.315 0 0" size="0.01"/>
      <site name="rotor2" pos="0 -0.315 0" size="0.01"/>
      <site name="rotor3" pos="-0.315 0 0" size="0.01"/>
      <site name="rotor4" pos="0 0.315 0" size="0.01"/>
      <camera name="onboard" pos="-0.6 0 0.25" xyaxes="0 -1 0 0.35 0 1"/>
    </body>
    <camera name="chase" mode="targetbody" target="quad" pos="-4 -4 1.5"/>
  </worldbody>
  <actuator>
    <general name="thrust1" site="rotor1" gear="0 0 1 0 0 8.004e-4"/>
    <general name="thrust2" site="rotor2" gear="0 0 1 0 0 -8.004e-4"/>
    <general name="thrust3" site="rotor3" gear="0 0 1 0 0 8.004e-4"/>
    <general name="thrust4" site="rotor4" gear="0 0 1 0 0 -8.004e-4"/>
  </actuator>
</mujoco>
