<!--
  aedist_ros port of rllab's Ant (rllab vendor/mujoco_models/ant.xml, the model cbfinn/maml_rl
  trains on), for aedist_ros/sim/ant_rllab.py (Gymnasium id aedist_ros/AntRllab-v0). Written
  for this project from the reference's geometry; the project's own Ant is mjcf/ant.xml.

  Units: SI. Lengths in m, density in kg/m^3 (5, so the masses come from the geometry), time in
  s, torques in N m, joint ranges in degrees here (compiler angle="degree"; MuJoCo stores rad).

  Kept from the reference exactly:
    * geometry: torso sphere r 0.25 m; four legs, each a fixed mount capsule (0.2, 0.2) m long
      in x, y, a thigh (0.2, 0.2) and a shin (0.4, 0.4), capsule radius 0.08 m; hips turn about
      the vertical axis (-30..30 deg), ankles about the horizontal axis across the leg
      (30..70 deg of bend, the sign following each leg's axis as in the reference);
    * bodies, joints and actuators in the reference's order (qpos: root, hip_1, ankle_1, ...,
      hip_4, ankle_4; actuators: hip_4, ankle_4, hip_1, ankle_1, hip_2, ankle_2, hip_3, ankle_3);
    * joints: damping 1 N m s/rad, armature 1 kg m^2 (the free root joint: 0 and 0);
    * motors: gear 1, ctrlrange -150..150 N m (the env maps the policy's normalised action
      a in [-1, 1] to 150 a N m and clips, rllab's normalize());
    * timestep 0.02 s, RK4 integrator (the env steps once per action: frame skip 1, as the
      reference's model defines no frame_skip numeric);
    * contact filter: body geoms contype 2 / conaffinity 1, floor contype 1 / conaffinity 1, so
      only body-floor pairs collide (no self-collision); condim 3, friction 1 0.5 0.5,
      solref 0.02 1, solimp 0.8 0.8 0.01, margin 0.01 m;
    * initial pose (keyframe "init", the reference's init_qpos numeric): torso at 0.55 m, ankles
      at +-1 rad; the env adds the reset noise.

  Contact semantics: NOT reproducible exactly. The reference was compiled by MuJoCo 1.31 with
  option collision="predefined" and geom gap="1" on every body geom. MuJoCo >= 2 has no
  collision="predefined" mode (pairs come from the contype/conaffinity filter and explicit
  <pair> elements), and in MuJoCo >= 2 a contact with margin 0.01 and gap 1 becomes active only
  below a distance of margin - gap = -0.99 m, which would switch every ant-floor contact off;
  the reference ant evidently stood on its floor, so 1.31 did not read gap that way. The closest
  modern model, chosen here: the default collision mode with the reference's contype /
  conaffinity filter (the same body-floor pairs), gap 0 (contacts active from 0.01 m, the
  reference margin), and the reference's solref / solimp (the three-number solimp; the two
  numbers MuJoCo >= 2 added take their defaults 0.5 2). The solver and friction cone are
  MuJoCo's current defaults (Newton, pyramidal). 1.31 also filled cfrc_ext in mj_forward; the
  env calls mj_rnePostConstraint for it.
-->
<mujoco model="aedist_ros_ant_rllab">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="0.02" integrator="RK4" gravity="0 0 -9.81"/>

  <default>
    <joint limited="true" armature="1" damping="1"/>
    <geom condim="3" conaffinity="0" margin="0.01" friction="1 0.5 0.5" solref="0.02 1"
          solimp="0.8 0.8 0.01" density="5" rgba="0.7 0.5 0.7 1"/>
    <default class="leg">
      <geom type="capsule" size="0.08" contype="2" conaffinity="1"/>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0 0 0" rgb2="0.8 0.8 0.8"
             width="100" height="100"/>
    <material name="ground" texture="grid" texrepeat="60 60" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light directional="true" diffuse="1 1 1" pos="0 0 1.3" dir="0 0 -1"/>
    <!-- 80 m x 80 m plane (half-extents 40 m) -->
    <geom name="floor" type="plane" size="40 40 40" material="ground" contype="1"
          conaffinity="1" condim="3" rgba="0.8 0.9 0.8 1"/>

    <body name="torso" pos="0 0 0.75" childclass="leg">
      <joint name="root" type="free" limited="false" armature="0" damping="0"/>
      <geom name="torso_geom" type="sphere" size="0.25"/>

      <!-- leg 1: +x +y -->
      <body name="leg_1" pos="0 0 0">
        <geom name="mount_1" fromto="0 0 0  0.2 0.2 0"/>
        <body name="thigh_1" pos="0.2 0.2 0">
          <joint name="hip_1" type="hinge" axis="0 0 1" range="-30 30"/>
          <geom name="thigh_1" fromto="0 0 0  0.2 0.2 0"/>
          <body name="shin_1" pos="0.2 0.2 0">
            <joint name="ankle_1" type="hinge" axis="-1 1 0" range="30 70"/>
            <geom name="shin_1" fromto="0 0 0  0.4 0.4 0"/>
          </body>
        </body>
      </body>
      <!-- leg 2: -x +y -->
      <body name="leg_2" pos="0 0 0">
        <geom name="mount_2" fromto="0 0 0  -0.2 0.2 0"/>
        <body name="thigh_2" pos="-0.2 0.2 0">
          <joint name="hip_2" type="hinge" axis="0 0 1" range="-30 30"/>
          <geom name="thigh_2" fromto="0 0 0  -0.2 0.2 0"/>
          <body name="shin_2" pos="-0.2 0.2 0">
            <joint name="ankle_2" type="hinge" axis="1 1 0" range="-70 -30"/>
            <geom name="shin_2" fromto="0 0 0  -0.4 0.4 0"/>
          </body>
        </body>
      </body>
      <!-- leg 3: -x -y -->
      <body name="leg_3" pos="0 0 0">
        <geom name="mount_3" fromto="0 0 0  -0.2 -0.2 0"/>
        <body name="thigh_3" pos="-0.2 -0.2 0">
          <joint name="hip_3" type="hinge" axis="0 0 1" range="-30 30"/>
          <geom name="thigh_3" fromto="0 0 0  -0.2 -0.2 0"/>
          <body name="shin_3" pos="-0.2 -0.2 0">
            <joint name="ankle_3" type="hinge" axis="-1 1 0" range="-70 -30"/>
            <geom name="shin_3" fromto="0 0 0  -0.4 -0.4 0"/>
          </body>
        </body>
      </body>
      <!-- leg 4: +x -y -->
      <body name="leg_4" pos="0 0 0">
        <geom name="mount_4" fromto="0 0 0  0.2 -0.2 0"/>
        <body name="thigh_4" pos="0.2 -0.2 0">
          <joint name="hip_4" type="hinge" axis="0 0 1" range="-30 30"/>
          <geom name="thigh_4" fromto="0 0 0  0.2 -0.2 0"/>
          <body name="shin_4" pos="0.2 -0.2 0">
            <joint name="ankle_4" type="hinge" axis="1 1 0" range="30 70"/>
            <geom name="shin_4" fromto="0 0 0  0.4 -0.4 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="hip_4" joint="hip_4" gear="1" ctrlrange="-150 150" ctrllimited="true"/>
    <motor name="ankle_4" joint="ankle_4" gear="1" ctrlrange="-150 150" ctrllimited="true"/>
    <motor name="hip_1" joint="hip_1" gear="1" ctrlrange="-150 150" ctrllimited="true"/>
    <motor name="ankle_1" joint="ankle_1" gear="1" ctrlrange="-150 150" ctrllimited="true"/>
    <motor name="hip_2" joint="hip_2" gear="1" ctrlrange="-150 150" ctrllimited="true"/>
    <motor name="ankle_2" joint="ankle_2" gear="1" ctrlrange="-150 150" ctrllimited="true"/>
    <motor name="hip_3" joint="hip_3" gear="1" ctrlrange="-150 150" ctrllimited="true"/>
    <motor name="ankle_3" joint="ankle_3" gear="1" ctrlrange="-150 150" ctrllimited="true"/>
  </actuator>

  <!-- the reference's init_qpos: torso 0.55 m high, upright; hips 0; ankles 1, -1, -1, 1 rad
       (qpos order: root x y z qw qx qy qz, hip_1 ankle_1 hip_2 ankle_2 hip_3 ankle_3 hip_4
       ankle_4) -->
  <keyframe>
    <key name="init" qpos="0 0 0.55 1 0 0 0  0 1 0 -1 0 -1 0 1"/>
  </keyframe>
</mujoco>
