<!--
  Icosahedral 6-bar tensegrity robot (SUPERball-class, full scale), aedist_ros.
  Opens on its own in MuJoCo's viewer:  python -m mujoco.viewer --mjcf=mjcf/tensegrity_6bar.xml

  Units: SI throughout (m, kg, s, N, N/m, N s/m, rad).

  Geometry (canonical frame, before the placement rotation below):
    three pairs of parallel struts along x, y and z; strut length L = 1.5 m (end-cap centre to
    end-cap centre); the two struts of a pair are 0.75 m (= L/2) apart, the equal-tension
    equilibrium of the icosahedral 6-bar:
      x-struts x0/x1: ends (-/+0.75, 0, -/+0.375)   y-struts y0/y1: ends (-/+0.375, -/+0.75, 0)
      z-struts z0/z1: ends (0, -/+0.375, -/+0.75)   (suffix m = the end at -L/2, p = at +L/2)
    each strut end is tied to the four nearest ends of the struts of the OTHER two pairs:
    24 cables, all equal, centre-to-centre 0.9186 m (= sqrt(6)/4 L).
    Placement: rotated so the closed cable triangle (x0m, y0m, z0m) lies on the ground, then
    turned by 0 deg about z (robot "forward" = +x), end caps 0.002 m above the floor.

  Struts (free bodies): aluminium tube 1.5 kg (cylinder r = 0.02 m, visual only) and two end
  caps of 1.0 kg each (sphere r = 0.05 m, housing motor + reel as on SUPERball):
  3.5 kg per strut, 21.0 kg robot.
  SUPERball: struts about 1.5-1.7 m and about 3.5 kg.

  Cables (spatial tendons): anchored on the end-cap surface (0.05 m off the strut axis, towards
  the neighbouring end), as on hardware, so cable tension resists the spin of a strut about its
  own axis (with anchors on the axis the struts spin freely and roll on their caps like wheels).
  Anchor-to-anchor nominal length Lc = 0.8186 m.
  Each cable is one tension-only actuator whose control u is the cable REST LENGTH (m):
      F = k*u - k*L - c*dL/dt,  clamped to [-Fmax, 0]   (negative = pulling; it never pushes)
    k    = 3000 N/m    series-elastic cable stiffness (SUPERball: 3,150 N/m actuated,
                        1,000 N/m passive; one value here since all 24 are actuated)
    c    = 200 N s/m   cable damping (SUPERball NTRT model: about 200 N s/m); acts only
                        while the cable is taut because of the clamp
    Fmax = 500 N       motor stall tension. The robot's own weight already loads cables to
                        up to 125 N at rest, so the ~40 N of the SUPERball reference could not
                        hold a 21 kg robot in this geometry; 500 N is about 2.4 x robot weight.
    pretension T0 = 100 N at the nominal shape: rest length L0 = Lc - T0/k = 0.7852 m
                        (10 N as on SUPERball lets the 21 kg robot sag and cables go slack;
                        with 100 N every cable stays taut at rest: 54-125 N measured).
    ctrlrange = L0 -/+ 0.35 Lc = [0.4987, 1.0717] m: reel in up to 0.286 m or pay
                        out the same. Motor reel speed is not modelled (the rest length follows
                        the command at once); the force limit and cable damping bound how fast
                        the shape can change.

  Contact: only the 12 end caps touch the floor (explicit pairs; every geom has contype =
  conaffinity = 0, so strut-strut and cable contacts are off). condim 6 with elliptic friction
  cones (isotropic, so the dynamics do not depend on the heading): sliding friction 1.0,
  torsional 0.01 m, rolling 0.01 m (rubber end caps). solref "0.0025 1": time constant = 2 x
  timestep, the stiffest MuJoCo allows.

  Air: density 1.2 kg/m^3, viscosity 1.8e-5 Pa s (MuJoCo's inertia-box drag). Negligible at
  rolling speeds (about 0.1 N at 0.5 m/s) but it bounds passive tumbling down a 30 deg slope to
  about 10 m/s (about 20 m/s without it), where end-cap impacts would otherwise sink the caps
  up to 2.7 cm into the ground. Measured over 60 s of random actions at -30, 0, 15 and 30 deg
  (6 seeds each) the worst end-cap penetration is 1.3 cm (1.7 cm under bang-bang actions);
  the tests allow 2 cm.

  Inclines: the floor stays the plane z = 0 and aedist_ros.sim.tensegrity tilts the gravity
  vector by the slope at reset (exact for a uniform rigid plane, in the plane's frame).

  Integration: timestep 0.00125 s, semi-implicit Euler. The cable damping is then explicit; with
  c dt / m at most about 0.9 for a strut end it is stable (tested: 60 s of random and of
  bang-bang actions at every incline), and a step costs about 25 % less than with implicitfast.
  The environment steps it 40 times per control step (50 ms, 20 Hz control).

  Sensors: len_<cable> (tendonpos, m), pos_<end> (framepos of the end-cap centre site, m),
  vel_<end> (framelinvel, m/s), all in the world frame.
-->
<mujoco model="tensegrity_6bar">
  <option timestep="0.00125" integrator="Euler" cone="elliptic" gravity="0 0 -9.81" density="1.2" viscosity="1.8e-5"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="2048"/>
    <map shadowclip="3"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.5 0.7 0.9" rgb2="0.9 0.95 1"
             width="256" height="256"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.25 0.32 0.4" rgb2="0.35 0.42 0.5"
             width="512" height="512" mark="edge" markrgb="0.6 0.6 0.6"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true"/>
    <material name="tube" rgba="0.85 0.55 0.2 1"/>
    <material name="cap" rgba="0.2 0.2 0.22 1"/>
    <material name="cable" rgba="0.1 0.55 0.9 1"/>
  </asset>
  <default>
    <geom contype="0" conaffinity="0"/>
    <site size="0.012" rgba="1 1 1 0"/>
  </default>
  <worldbody>
    <light name="sun" pos="0 0 8" dir="0.15 0.1 -1" directional="true" castshadow="true" diffuse="0.6 0.6 0.6"/>
    <light name="fill" pos="0 0 6" dir="0 0 -1" directional="true" castshadow="false" diffuse="0.3 0.3 0.3"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid"/>
    <camera name="overview" pos="-4 -4 3" xyaxes="1 -1 0 0.35 0.35 1" mode="trackcom"/>
    <body name="bar_x0" pos="0.216506 0.216506 0.485013" zaxis="0.788675 -0.211325 0.57735">
      <freejoint name="bar_x0"/>
      <geom name="tube_x0" type="cylinder" size="0.02 0.7" mass="1.5" material="tube"/>
      <geom name="cap_x0m" type="sphere" size="0.05" pos="0 0 -0.75" mass="1.0" material="cap"/>
      <site name="end_x0m" pos="0 0 -0.75"/>
      <site name="anc_x0m_y0m" pos="0.002735 -0.045562 -0.729588"/>
      <site name="anc_x0m_y0p" pos="-0.03809 0.025149 -0.729588"/>
      <site name="anc_x0m_z0m" pos="0.027884 -0.007471 -0.709175"/>
      <site name="anc_x0m_z1m" pos="0.007471 0.027884 -0.709175"/>
      <geom name="cap_x0p" type="sphere" size="0.05" pos="0 0 0.75" mass="1.0" material="cap"/>
      <site name="end_x0p" pos="0 0 0.75"/>
      <site name="anc_x0p_y1m" pos="0.002735 -0.045562 0.729588"/>
      <site name="anc_x0p_y1p" pos="-0.03809 0.025149 0.729588"/>
      <site name="anc_x0p_z0m" pos="0.027884 -0.007471 0.709175"/>
      <site name="anc_x0p_z1m" pos="0.007471 0.027884 0.709175"/>
    </body>
    <body name="bar_x1" pos="-0.216506 -0.216506 0.918025" zaxis="0.788675 -0.211325 0.57735">
      <freejoint name="bar_x1"/>
      <geom name="tube_x1" type="cylinder" size="0.02 0.7" mass="1.5" material="tube"/>
      <geom name="cap_x1m" type="sphere" size="0.05" pos="0 0 -0.75" mass="1.0" material="cap"/>
      <site name="end_x1m" pos="0 0 -0.75"/>
      <site name="anc_x1m_y0m" pos="0.03809 -0.025149 -0.729588"/>
      <site name="anc_x1m_y0p" pos="-0.002735 0.045562 -0.729588"/>
      <site name="anc_x1m_z0p" pos="-0.007471 -0.027884 -0.709175"/>
      <site name="anc_x1m_z1p" pos="-0.027884 0.007471 -0.709175"/>
      <geom name="cap_x1p" type="sphere" size="0.05" pos="0 0 0.75" mass="1.0" material="cap"/>
      <site name="end_x1p" pos="0 0 0.75"/>
      <site name="anc_x1p_y1m" pos="0.03809 -0.025149 0.729588"/>
      <site name="anc_x1p_y1p" pos="-0.002735 0.045562 0.729588"/>
      <site name="anc_x1p_z0p" pos="-0.007471 -0.027884 0.709175"/>
      <site name="anc_x1p_z1p" pos="-0.027884 0.007471 0.709175"/>
    </body>
    <body name="bar_y0" pos="-0.295753 0.079247 0.485013" zaxis="-0.211325 0.788675 0.57735">
      <freejoint name="bar_y0"/>
      <geom name="tube_y0" type="cylinder" size="0.02 0.7" mass="1.5" material="tube"/>
      <geom name="cap_y0m" type="sphere" size="0.05" pos="0 0 -0.75" mass="1.0" material="cap"/>
      <site name="end_y0m" pos="0 0 -0.75"/>
      <site name="anc_y0m_x0m" pos="-0.007471 0.027884 -0.709175"/>
      <site name="anc_y0m_x1m" pos="-0.027884 -0.007471 -0.709175"/>
      <site name="anc_y0m_z0m" pos="0.03809 0.025149 -0.729588"/>
      <site name="anc_y0m_z0p" pos="-0.002735 -0.045562 -0.729588"/>
      <geom name="cap_y0p" type="sphere" size="0.05" pos="0 0 0.75" mass="1.0" material="cap"/>
      <site name="end_y0p" pos="0 0 0.75"/>
      <site name="anc_y0p_x0m" pos="-0.007471 0.027884 0.709175"/>
      <site name="anc_y0p_x1m" pos="-0.027884 -0.007471 0.709175"/>
      <site name="anc_y0p_z1m" pos="0.03809 0.025149 0.729588"/>
      <site name="anc_y0p_z1p" pos="-0.002735 -0.045562 0.729588"/>
    </body>
    <body name="bar_y1" pos="0.295753 -0.079247 0.918025" zaxis="-0.211325 0.788675 0.57735">
      <freejoint name="bar_y1"/>
      <geom name="tube_y1" type="cylinder" size="0.02 0.7" mass="1.5" material="tube"/>
      <geom name="cap_y1m" type="sphere" size="0.05" pos="0 0 -0.75" mass="1.0" material="cap"/>
      <site name="end_y1m" pos="0 0 -0.75"/>
      <site name="anc_y1m_x0p" pos="0.027884 0.007471 -0.709175"/>
      <site name="anc_y1m_x1p" pos="0.007471 -0.027884 -0.709175"/>
      <site name="anc_y1m_z0m" pos="0.002735 0.045562 -0.729588"/>
      <site name="anc_y1m_z0p" pos="-0.03809 -0.025149 -0.729588"/>
      <geom name="cap_y1p" type="sphere" size="0.05" pos="0 0 0.75" mass="1.0" material="cap"/>
      <site name="end_y1p" pos="0 0 0.75"/>
      <site name="anc_y1p_x0p" pos="0.027884 0.007471 0.709175"/>
      <site name="anc_y1p_x1p" pos="0.007471 -0.027884 0.709175"/>
      <site name="anc_y1p_z1m" pos="0.002735 0.045562 0.729588"/>
      <site name="anc_y1p_z1p" pos="-0.03809 -0.025149 0.729588"/>
    </body>
    <body name="bar_z0" pos="0.079247 -0.295753 0.485013" zaxis="-0.57735 -0.57735 0.57735">
      <freejoint name="bar_z0"/>
      <geom name="tube_z0" type="cylinder" size="0.02 0.7" mass="1.5" material="tube"/>
      <geom name="cap_z0m" type="sphere" size="0.05" pos="0 0 -0.75" mass="1.0" material="cap"/>
      <site name="end_z0m" pos="0 0 -0.75"/>
      <site name="anc_z0m_x0m" pos="-0.040825 0.020412 -0.729588"/>
      <site name="anc_z0m_x0p" pos="0.040825 0.020412 -0.729588"/>
      <site name="anc_z0m_y0m" pos="-0.020412 -0.020412 -0.709175"/>
      <site name="anc_z0m_y1m" pos="0.020412 -0.020412 -0.709175"/>
      <geom name="cap_z0p" type="sphere" size="0.05" pos="0 0 0.75" mass="1.0" material="cap"/>
      <site name="end_z0p" pos="0 0 0.75"/>
      <site name="anc_z0p_x1m" pos="-0.040825 0.020412 0.729588"/>
      <site name="anc_z0p_x1p" pos="0.040825 0.020412 0.729588"/>
      <site name="anc_z0p_y0m" pos="-0.020412 -0.020412 0.709175"/>
      <site name="anc_z0p_y1m" pos="0.020412 -0.020412 0.709175"/>
    </body>
    <body name="bar_z1" pos="-0.079247 0.295753 0.918025" zaxis="-0.57735 -0.57735 0.57735">
      <freejoint name="bar_z1"/>
      <geom name="tube_z1" type="cylinder" size="0.02 0.7" mass="1.5" material="tube"/>
      <geom name="cap_z1m" type="sphere" size="0.05" pos="0 0 -0.75" mass="1.0" material="cap"/>
      <site name="end_z1m" pos="0 0 -0.75"/>
      <site name="anc_z1m_x0m" pos="-0.040825 -0.020412 -0.729588"/>
      <site name="anc_z1m_x0p" pos="0.040825 -0.020412 -0.729588"/>
      <site name="anc_z1m_y0p" pos="-0.020412 0.020412 -0.709175"/>
      <site name="anc_z1m_y1p" pos="0.020412 0.020412 -0.709175"/>
      <geom name="cap_z1p" type="sphere" size="0.05" pos="0 0 0.75" mass="1.0" material="cap"/>
      <site name="end_z1p" pos="0 0 0.75"/>
      <site name="anc_z1p_x1m" pos="-0.040825 -0.020412 0.729588"/>
      <site name="anc_z1p_x1p" pos="0.040825 -0.020412 0.729588"/>
      <site name="anc_z1p_y0p" pos="-0.020412 0.020412 0.709175"/>
      <site name="anc_z1p_y1p" pos="0.020412 0.020412 0.709175"/>
    </body>
  </worldbody>
  <contact>
    <pair name="floor_x0m" geom1="cap_x0m" geom2="floor" condim="6" friction="1.0 1.0 0.01 0.01 0.01" solref="0.0025 1"/>
    <pair name="floor_x0p" geom1="cap_x0p" geom2="floor" condim="6" friction="1.0 1.0 0.01 0.01 0.01" solref="0.0025 1"/>
    <pair name="floor_x1m" geom1="cap_x1m" geom2="floor" condim="6" friction="1.0 1.0 0.01 0.01 0.01" solref="0.0025 1"/>
    <pair name="floor_x1p" geom1="cap_x1p" geom2="floor" condim="6" friction="1.0 1.0 0.01 0.01 0.01" solref="0.0025 1"/>
    <pair name="floor_y0m" geom1="cap_y0m" geom2="floor" condim="6" friction="1.0 1.0 0.01 0.01 0.01" solref="0.0025 1"/>
    <pair name="floor_y0p" geom1="cap_y0p" geom2="floor" condim="6" friction="1.0 1.0 0.01 0.01 0.01" solref="0.0025 1"/>
    <pair name="floor_y1m" geom1="cap_y1m" geom2="floor" condim="6" friction="1.0 1.0 0.01 0.01 0.01" solref="0.0025 1"/>
    <pair name="floor_y1p" geom1="cap_y1p" geom2="floor" condim="6" friction="1.0 1.0 0.01 0.01 0.01" solref="0.0025 1"/>
    <pair name="floor_z0m" geom1="cap_z0m" geom2="floor" condim="6" friction="1.0 1.0 0.01 0.01 0.01" solref="0.0025 1"/>
    <pair name="floor_z0p" geom1="cap_z0p" geom2="floor" condim="6" friction="1.0 1.0 0.01 0.01 0.01" solref="0.0025 1"/>
    <pair name="floor_z1m" geom1="cap_z1m" geom2="floor" condim="6" friction="1.0 1.0 0.01 0.01 0.01" solref="0.0025 1"/>
    <pair name="floor_z1p" geom1="cap_z1p" geom2="floor" condim="6" friction="1.0 1.0 0.01 0.01 0.01" solref="0.0025 1"/>
  </contact>
  <tendon>
    <spatial name="cable_x0m_y0m" width="0.01" material="cable">
      <site site="anc_x0m_y0m"/>
      <site site="anc_y0m_x0m"/>
    </spatial>
    <spatial name="cable_x0m_y0p" width="0.01" material="cable">
      <site site="anc_x0m_y0p"/>
      <site site="anc_y0p_x0m"/>
    </spatial>
    <spatial name="cable_x0m_z0m" width="0.01" material="cable">
      <site site="anc_x0m_z0m"/>
      <site site="anc_z0m_x0m"/>
    </spatial>
    <spatial name="cable_x0m_z1m" width="0.01" material="cable">
      <site site="anc_x0m_z1m"/>
      <site site="anc_z1m_x0m"/>
    </spatial>
    <spatial name="cable_x0p_y1m" width="0.01" material="cable">
      <site site="anc_x0p_y1m"/>
      <site site="anc_y1m_x0p"/>
    </spatial>
    <spatial name="cable_x0p_y1p" width="0.01" material="cable">
      <site site="anc_x0p_y1p"/>
      <site site="anc_y1p_x0p"/>
    </spatial>
    <spatial name="cable_x0p_z0m" width="0.01" material="cable">
      <site site="anc_x0p_z0m"/>
      <site site="anc_z0m_x0p"/>
    </spatial>
    <spatial name="cable_x0p_z1m" width="0.01" material="cable">
      <site site="anc_x0p_z1m"/>
      <site site="anc_z1m_x0p"/>
    </spatial>
    <spatial name="cable_x1m_y0m" width="0.01" material="cable">
      <site site="anc_x1m_y0m"/>
      <site site="anc_y0m_x1m"/>
    </spatial>
    <spatial name="cable_x1m_y0p" width="0.01" material="cable">
      <site site="anc_x1m_y0p"/>
      <site site="anc_y0p_x1m"/>
    </spatial>
    <spatial name="cable_x1m_z0p" width="0.01" material="cable">
      <site site="anc_x1m_z0p"/>
      <site site="anc_z0p_x1m"/>
    </spatial>
    <spatial name="cable_x1m_z1p" width="0.01" material="cable">
      <site site="anc_x1m_z1p"/>
      <site site="anc_z1p_x1m"/>
    </spatial>
    <spatial name="cable_x1p_y1m" width="0.01" material="cable">
      <site site="anc_x1p_y1m"/>
      <site site="anc_y1m_x1p"/>
    </spatial>
    <spatial name="cable_x1p_y1p" width="0.01" material="cable">
      <site site="anc_x1p_y1p"/>
      <site site="anc_y1p_x1p"/>
    </spatial>
    <spatial name="cable_x1p_z0p" width="0.01" material="cable">
      <site site="anc_x1p_z0p"/>
      <site site="anc_z0p_x1p"/>
    </spatial>
    <spatial name="cable_x1p_z1p" width="0.01" material="cable">
      <site site="anc_x1p_z1p"/>
      <site site="anc_z1p_x1p"/>
    </spatial>
    <spatial name="cable_y0m_z0m" width="0.01" material="cable">
      <site site="anc_y0m_z0m"/>
      <site site="anc_z0m_y0m"/>
    </spatial>
    <spatial name="cable_y0m_z0p" width="0.01" material="cable">
      <site site="anc_y0m_z0p"/>
      <site site="anc_z0p_y0m"/>
    </spatial>
    <spatial name="cable_y0p_z1m" width="0.01" material="cable">
      <site site="anc_y0p_z1m"/>
      <site site="anc_z1m_y0p"/>
    </spatial>
    <spatial name="cable_y0p_z1p" width="0.01" material="cable">
      <site site="anc_y0p_z1p"/>
      <site site="anc_z1p_y0p"/>
    </spatial>
    <spatial name="cable_y1m_z0m" width="0.01" material="cable">
      <site site="anc_y1m_z0m"/>
      <site site="anc_z0m_y1m"/>
    </spatial>
    <spatial name="cable_y1m_z0p" width="0.01" material="cable">
      <site site="anc_y1m_z0p"/>
      <site site="anc_z0p_y1m"/>
    </spatial>
    <spatial name="cable_y1p_z1m" width="0.01" material="cable">
      <site site="anc_y1p_z1m"/>
      <site site="anc_z1m_y1p"/>
    </spatial>
    <spatial name="cable_y1p_z1p" width="0.01" material="cable">
      <site site="anc_y1p_z1p"/>
      <site site="anc_z1p_y1p"/>
    </spatial>
  </tendon>
  <actuator>
    <!-- u = rest length (m); F = 3000 u - 3000 L - 200 dL/dt, clamped to [-500, 0] N -->
    <general name="cable_x0m_y0m" tendon="cable_x0m_y0m" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_x0m_y0p" tendon="cable_x0m_y0p" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_x0m_z0m" tendon="cable_x0m_z0m" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_x0m_z1m" tendon="cable_x0m_z1m" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_x0p_y1m" tendon="cable_x0p_y1m" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_x0p_y1p" tendon="cable_x0p_y1p" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_x0p_z0m" tendon="cable_x0p_z0m" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_x0p_z1m" tendon="cable_x0p_z1m" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_x1m_y0m" tendon="cable_x1m_y0m" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_x1m_y0p" tendon="cable_x1m_y0p" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_x1m_z0p" tendon="cable_x1m_z0p" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_x1m_z1p" tendon="cable_x1m_z1p" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_x1p_y1m" tendon="cable_x1p_y1m" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_x1p_y1p" tendon="cable_x1p_y1p" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_x1p_z0p" tendon="cable_x1p_z0p" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_x1p_z1p" tendon="cable_x1p_z1p" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_y0m_z0m" tendon="cable_y0m_z0m" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_y0m_z0p" tendon="cable_y0m_z0p" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_y0p_z1m" tendon="cable_y0p_z1m" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_y0p_z1p" tendon="cable_y0p_z1p" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_y1m_z0m" tendon="cable_y1m_z0m" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_y1m_z0p" tendon="cable_y1m_z0p" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_y1p_z1m" tendon="cable_y1p_z1m" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
    <general name="cable_y1p_z1p" tendon="cable_y1p_z1p" ctrllimited="true" ctrlrange="0.498730 1.071721"
             forcelimited="true" forcerange="-500 0" gaintype="fixed" gainprm="3000"
             biastype="affine" biasprm="0 -3000 -200"/>
  </actuator>
  <sensor>
    <tendonpos name="len_x0m_y0m" tendon="cable_x0m_y0m"/>
    <tendonpos name="len_x0m_y0p" tendon="cable_x0m_y0p"/>
    <tendonpos name="len_x0m_z0m" tendon="cable_x0m_z0m"/>
    <tendonpos name="len_x0m_z1m" tendon="cable_x0m_z1m"/>
    <tendonpos name="len_x0p_y1m" tendon="cable_x0p_y1m"/>
    <tendonpos name="len_x0p_y1p" tendon="cable_x0p_y1p"/>
    <tendonpos name="len_x0p_z0m" tendon="cable_x0p_z0m"/>
    <tendonpos name="len_x0p_z1m" tendon="cable_x0p_z1m"/>
    <tendonpos name="len_x1m_y0m" tendon="cable_x1m_y0m"/>
    <tendonpos name="len_x1m_y0p" tendon="cable_x1m_y0p"/>
    <tendonpos name="len_x1m_z0p" tendon="cable_x1m_z0p"/>
    <tendonpos name="len_x1m_z1p" tendon="cable_x1m_z1p"/>
    <tendonpos name="len_x1p_y1m" tendon="cable_x1p_y1m"/>
    <tendonpos name="len_x1p_y1p" tendon="cable_x1p_y1p"/>
    <tendonpos name="len_x1p_z0p" tendon="cable_x1p_z0p"/>
    <tendonpos name="len_x1p_z1p" tendon="cable_x1p_z1p"/>
    <tendonpos name="len_y0m_z0m" tendon="cable_y0m_z0m"/>
    <tendonpos name="len_y0m_z0p" tendon="cable_y0m_z0p"/>
    <tendonpos name="len_y0p_z1m" tendon="cable_y0p_z1m"/>
    <tendonpos name="len_y0p_z1p" tendon="cable_y0p_z1p"/>
    <tendonpos name="len_y1m_z0m" tendon="cable_y1m_z0m"/>
    <tendonpos name="len_y1m_z0p" tendon="cable_y1m_z0p"/>
    <tendonpos name="len_y1p_z1m" tendon="cable_y1p_z1m"/>
    <tendonpos name="len_y1p_z1p" tendon="cable_y1p_z1p"/>
    <framepos name="pos_x0m" objtype="site" objname="end_x0m"/>
    <framepos name="pos_x0p" objtype="site" objname="end_x0p"/>
    <framepos name="pos_x1m" objtype="site" objname="end_x1m"/>
    <framepos name="pos_x1p" objtype="site" objname="end_x1p"/>
    <framepos name="pos_y0m" objtype="site" objname="end_y0m"/>
    <framepos name="pos_y0p" objtype="site" objname="end_y0p"/>
    <framepos name="pos_y1m" objtype="site" objname="end_y1m"/>
    <framepos name="pos_y1p" objtype="site" objname="end_y1p"/>
    <framepos name="pos_z0m" objtype="site" objname="end_z0m"/>
    <framepos name="pos_z0p" objtype="site" objname="end_z0p"/>
    <framepos name="pos_z1m" objtype="site" objname="end_z1m"/>
    <framepos name="pos_z1p" objtype="site" objname="end_z1p"/>
    <framelinvel name="vel_x0m" objtype="site" objname="end_x0m"/>
    <framelinvel name="vel_x0p" objtype="site" objname="end_x0p"/>
    <framelinvel name="vel_x1m" objtype="site" objname="end_x1m"/>
    <framelinvel name="vel_x1p" objtype="site" objname="end_x1p"/>
    <framelinvel name="vel_y0m" objtype="site" objname="end_y0m"/>
    <framelinvel name="vel_y0p" objtype="site" objname="end_y0p"/>
    <framelinvel name="vel_y1m" objtype="site" objname="end_y1m"/>
    <framelinvel name="vel_y1p" objtype="site" objname="end_y1p"/>
    <framelinvel name="vel_z0m" objtype="site" objname="end_z0m"/>
    <framelinvel name="vel_z0p" objtype="site" objname="end_z0p"/>
    <framelinvel name="vel_z1m" objtype="site" objname="end_z1m"/>
    <framelinvel name="vel_z1p" objtype="site" objname="end_z1p"/>
  </sensor>
</mujoco>
