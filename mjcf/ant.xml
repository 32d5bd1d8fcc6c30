<!--
  aedist_ros Ant: an Ant-class quadruped (sphere torso, four legs of two hinges each) on flat
  ground, written for the project (task families ant_direction / ant_velocity / ant_goal, see
  aedist_ros/sim/ant.py).

  Units: SI throughout. Lengths in metres, masses in kilograms (from geometry at density
  5 kg/m^3, the classic Ant's light build), time in seconds, torques in newton-metres, joint
  ranges in degrees in this file (compiler angle="degree"; MuJoCo stores radians).

  Timing: timestep 0.01 s; the environment applies each action for frame_skip = 5 steps, so one
  environment step is 0.05 s (20 Hz control), as in the classic Ant. The integrator is MuJoCo's
  semi-implicit "Euler", which integrates the joint damping implicitly: with no
  velocity-dependent actuators it gives the same trajectory as "implicitfast" here, runs about
  3 times faster than the classic Ant's RK4 and is stable at 0.01 s.

  Layout (every body's frame is documented next to it):
    torso         free joint "root"; sphere of radius 0.25 m, starts with its centre 0.55 m high
                  (with zero torque the legs splay to the ankle limit and it rests at ~0.36 m)
    hip_<leg>     hinge "hip_<leg>" about the torso's vertical axis, range -30..30 deg
    shin_<leg>    hinge "ankle_<leg>" about the leg's horizontal cross axis, range -20..20 deg;
                  at 0 deg the shin points outwards and 50 deg below horizontal (so the absolute
                  bend covers 30..70 deg below horizontal, like the classic Ant's ankle)
  Legs <leg> in actuator order: fl (front left, +x+y), fr (front right, +x-y), bl (back left,
  -x+y), br (back right, -x-y). "Front" is +x, the direction the ant_direction task rewards.

  Actuators: 8 torque motors, one per hinge, in the order hip_fl, ankle_fl, hip_fr, ankle_fr,
  hip_bl, ankle_bl, hip_br, ankle_br. Control (the environment's action) is normalised:
  ctrlrange -1..1, and the joint torque is gear * ctrl = up to +-150 N m (with armature 1 kg m^2
  per joint, as in the classic Ant, which keeps the light legs' motion well conditioned).

  Contact: only the floor collides with the body (body geoms contype 1 / conaffinity 0, floor
  conaffinity 1), so the legs never collide with each other; condim 3 (sliding friction only),
  friction 1.0 sliding, overdamped contact (solref 0.02 s, damping ratio 2).
-->
<mujoco model="aedist_ros_ant">
  <compiler angle="degree" inertiafromgeom="true" autolimits="true"/>
  <!-- timestep in s; gravity in m/s^2 -->
  <option timestep="0.01" integrator="Euler" gravity="0 0 -9.81"/>

  <default>
    <!-- torque motor: torque = gear * ctrl, ctrl clamped to ctrlrange -->
    <motor gear="150" ctrlrange="-1 1"/>
    <default class="ant">
      <!-- joint damping in N m s/rad, armature (rotor inertia) in kg m^2 -->
      <joint type="hinge" damping="1" armature="1" limited="true"/>
      <!-- density in kg/m^3; friction = sliding, torsional, rolling; solref = contact time
           constant (s) and damping ratio: overdamped (2) so that the light ant does not bounce
           off the floor at the 0.01 s step (random-action episodes then last about as long as
           the classic RK4 Ant's, about 60 steps, instead of about 33) -->
      <geom type="capsule" size="0.08" density="5" condim="3" friction="1 0.5 0.5"
            solref="0.02 2" contype="1" conaffinity="0" rgba="0.85 0.55 0.25 1"/>
    </default>
  </default>

  <visual>
    <headlight ambient="0.3 0.3 0.3" diffuse="0.6 0.6 0.6"/>
    <map znear="0.01"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.45 0.6 0.8" rgb2="0 0 0"
             width="256" height="256"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.25 0.3" rgb2="0.35 0.4 0.45"
             width="256" height="256" mark="edge" markrgb="0.6 0.6 0.6"/>
    <material name="ground" texture="grid" texrepeat="40 40" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light name="sun" directional="true" pos="0 0 5" dir="0 0 -1" diffuse="0.7 0.7 0.7"/>
    <!-- flat ground: a 200 m x 200 m plane (size = half-extents in m) -->
    <geom name="floor" type="plane" size="100 100 0.1" material="ground"
          contype="1" conaffinity="1"/>
    <!-- a contact uses the larger friction of its two geoms, i.e. the ant's 1.0 -->

    <body name="torso" pos="0 0 0.55" childclass="ant">
      <camera name="track" mode="trackcom" pos="0 -4 1.5" xyaxes="1 0 0 0 0.35 0.94"/>
      <freejoint name="root"/>
      <geom name="torso_geom" type="sphere" size="0.25"/>
      <!-- fixed leg mounts on the torso, 0.28 m long along each leg's azimuth -->
      <geom name="mount_fl" fromto="0 0 0  0.198 0.198 0"/>
      <geom name="mount_fr" fromto="0 0 0  0.198 -0.198 0"/>
      <geom name="mount_bl" fromto="0 0 0  -0.198 0.198 0"/>
      <geom name="mount_br" fromto="0 0 0  -0.198 -0.198 0"/>

      <!-- each hip frame is rotated so that its x axis points out along the leg -->
      <body name="hip_fl" pos="0.198 0.198 0" euler="0 0 45">
        <joint name="hip_fl" axis="0 0 1" range="-30 30"/>
        <geom name="thigh_fl" fromto="0 0 0  0.28 0 0"/>
        <body name="shin_fl" pos="0.28 0 0">
          <!-- +angle about +y bends the shin down -->
          <joint name="ankle_fl" axis="0 1 0" range="-20 20"/>
          <geom name="shin_fl" fromto="0 0 0  0.36 0 -0.43"/>
        </body>
      </body>
      <body name="hip_fr" pos="0.198 -0.198 0" euler="0 0 -45">
        <joint name="hip_fr" axis="0 0 1" range="-30 30"/>
        <geom name="thigh_fr" fromto="0 0 0  0.28 0 0"/>
        <body name="shin_fr" pos="0.28 0 0">
          <joint name="ankle_fr" axis="0 1 0" range="-20 20"/>
          <geom name="shin_fr" fromto="0 0 0  0.36 0 -0.43"/>
        </body>
      </body>
      <body name="hip_bl" pos="-0.198 0.198 0" euler="0 0 135">
        <joint name="hip_bl" axis="0 0 1" range="-30 30"/>
        <geom name="thigh_bl" fromto="0 0 0  0.28 0 0"/>
        <body name="shin_bl" pos="0.28 0 0">
          <joint name="ankle_bl" axis="0 1 0" range="-20 20"/>
          <geom name="shin_bl" fromto="0 0 0  0.36 0 -0.43"/>
        </body>
      </body>
      <body name="hip_br" pos="-0.198 -0.198 0" euler="0 0 -135">
        <joint name="hip_br" axis="0 0 1" range="-30 30"/>
        <geom name="thigh_br" fromto="0 0 0  0.28 0 0"/>
        <body name="shin_br" pos="0.28 0 0">
          <joint name="ankle_br" axis="0 1 0" range="-20 20"/>
          <geom name="shin_br" fromto="0 0 0  0.36 0 -0.43"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="hip_fl" joint="hip_fl"/>
    <motor name="ankle_fl" joint="ankle_fl"/>
    <motor name="hip_fr" joint="hip_fr"/>
    <motor name="ankle_fr" joint="ankle_fr"/>
    <motor name="hip_bl" joint="hip_bl"/>
    <motor name="ankle_bl" joint="ankle_bl"/>
    <motor name="hip_br" joint="hip_br"/>
    <motor name="ankle_br" joint="ankle_br"/>
  </actuator>
</mujoco>
