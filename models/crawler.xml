<!--
  Crawling two-link robot arm of Park, Kim & Kang (2005), Section 3 (after Kimura & Kobayashi).

  A box body rests on the floor; a two-link arm is hinged 32 cm forward of and 18 cm above the
  body's bottom-rear corner. The arm tip grips the floor and drags the low-friction body
  forward. The model is planar (x forward, z up); the body can slide in x and z and pitch about
  its bottom-rear edge so that it tilts nose-up when the tip presses on the floor.

  Conventions (shared with rlsnac/spec.py):
  * SI units (m, kg, s); joint ranges below are in degrees (compiler angle="degree").
  * All hinges turn about -y, so a positive angle turns +x towards +z ("up", counter-clockwise
    seen with +x to the right and +z up). A MuJoCo hinge about +y would turn +x towards -z.
  * shoulder = upper arm from the body's horizontal, elbow = forearm from the upper-arm axis.
    With qpos = 0 the whole arm points along +x.

  Actuation (driven by rlsnac/crawler.py): each joint has an `intvelocity` servo whose
  activation is the joint *target*. One control step of 0.4 s = 80 substeps of 5 ms:
  a 0.3 s ramp during which ctrl (rad/s) is a trapezoidal velocity profile that moves the target
  by a_i (12 deg + eps_i), then a 0.1 s hold with ctrl = 0. actlimited + inheritrange clip the
  target to the joint range inside MuJoCo, so no Python runs per substep.
-->
<mujoco model="crawler">
  <!-- autolimits: a range implies limited="true". Keyframe qpos/act are NOT converted by
       angle="degree" (they stay in radians), neither are ctrlrange/actrange; joint ranges are. -->
  <compiler angle="degree" autolimits="true"/>

  <!-- timestep 5 ms: 80 substeps per 0.4 s control step (~0.4 ms of CPU per control step).
       integrator="Euler" (semi-implicit), NOT implicitfast/implicit: those integrate the servo
       damping kv after the contact solve, which let the gripping tip creep ~8 % of the body's
       travel (measured); with Euler the creep is < 1 %. Euler treats kv explicitly, so it is
       stable only while (w h)^2 + 2 (kv / I) h < 4 (w^2 = kp / I, h = timestep); the armature
       and kp below keep that <= 2.2 over the whole joint range (kp 400 with armature 0.01
       diverged). cone="elliptic" + impratio="10": halved the residual creep vs impratio 1. -->
  <option timestep="0.005" integrator="Euler" cone="elliptic" impratio="10"/>

  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="2048"/>
  </visual>

  <default>
    <default class="crawler">
      <!-- armature 0.03 kg m^2 (reflected motor rotor inertia, larger than the links' own
           ~0.01 kg m^2): it bounds the servo's natural frequency for the explicit integrator. -->
      <joint armature="0.03" damping="0"/>
      <!-- Body DoFs: free sliding/pitching, no armature, no damping: only contacts act. -->
      <default class="root">
        <joint armature="0" limited="false"/>
      </default>
      <default class="arm_joint">
        <!-- axis -y: positive angle = raising (see header). -->
        <joint type="hinge" axis="0 -1 0"/>
      </default>
      <!-- Servo: torque = kp (act - q) - kv qdot, act integrates ctrl (rad/s) and is clipped to
           the joint range (inheritrange="1" copies the compiled joint range, in radians, into
           actrange; a literal actrange would not be converted from degrees).
           kp = 300 N m/rad: the joint ends each control step within ~0.3 deg of its target, and
           the arm's weight sags it only ~0.12 deg at home (s_0 within 0.01 of [0, 0]).
           dampratio="1": critically damped about the reflected inertia, no overshoot.
           ctrlrange +-2 rad/s covers the peak ramp rate 16 deg / (0.75 * 0.3 s) = 1.24 rad/s;
           forcerange +-30 N m is never reached in the gait (a safety bound only). -->
      <default class="servo">
        <intvelocity kp="300" dampratio="1" inheritrange="1" ctrlrange="-2 2"
          forcerange="-30 30"/>
      </default>
      <!-- Body collision box: 1 kg (not given by the paper; a heavier body loads the tip more
           and increased both slip and tracking error). Friction 0.1 = the floor's, see floor. -->
      <default class="body">
        <geom type="box" contype="1" conaffinity="0" friction="0.1 0.005 0.0001" mass="1"
          rgba="0.8 0.6 0.3 1"/>
      </default>
      <!-- Arm links: visual/inertial only (contype = conaffinity = 0), so the upper arm may pass
           through the front of the body and never touches the floor. -->
      <default class="link">
        <geom type="capsule" size="0.012" contype="0" conaffinity="0" rgba="0.3 0.5 0.8 1"/>
      </default>
      <!-- Tip: the only arm geom that collides (with the floor only: the body has conaffinity 0).
           friction 2 so that it grips: MuJoCo takes the MAX of the two geoms' friction at equal
           priority, so tip-floor = 2 and body-floor = 0.1. -->
      <default class="tip">
        <geom type="sphere" size="0.015" contype="1" conaffinity="0" friction="2 0.005 0.0001"
          mass="0.01" rgba="0.9 0.2 0.2 1"/>
      </default>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.15 0.25 0.35" rgb2="0.35 0.45 0.55"
      width="512" height="512" mark="edge" markrgb="0.6 0.6 0.6"/>
    <!-- 0.2 m checker squares (texuniform), so the crawl is visible in videos. -->
    <material name="grid" texture="grid" texrepeat="5 5" texuniform="true" reflectance="0.1"/>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.4 0.6 0.8" rgb2="0 0 0"
      width="512" height="512"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0.3 -1" directional="true" diffuse="0.8 0.8 0.8"/>
    <!-- Floor: friction 0.1 (low). It must stay low: friction combines by MAX, so a high-friction
         floor would also make the body stick. The tip's own friction 2 makes it grip. -->
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="1"
      friction="0.1 0.005 0.0001"/>
    <!-- Side view of the start area, looking along +y. -->
    <camera name="fixed" pos="0.5 -2.2 0.5" xyaxes="1 0 0 0 0.2 1"/>

    <!-- Torso frame origin = the body's bottom-rear corner (x forward, z up), on the floor. -->
    <body name="torso" childclass="crawler">
      <!-- Follows the body's centre of mass from the side. -->
      <camera name="tracking" mode="trackcom" pos="0.4 -1.6 0.45" xyaxes="1 0 0 0 0.2 1"/>
      <joint name="root_x" class="root" type="slide" axis="1 0 0"/>
      <joint name="root_z" class="root" type="slide" axis="0 0 1"/>
      <!-- Pitch about the bottom-rear edge, positive = nose up. -->
      <joint name="root_pitch" class="root" type="hinge" axis="0 -1 0"/>
      <!-- 40 cm long (spec.BODY_LENGTH_CM), 20 cm high, 20 cm wide; bottom at z = 0. -->
      <geom name="body" class="body" pos="0.2 0 0.1" size="0.2 0.1 0.1"/>

      <!-- Shoulder at (32, 18) cm from the bottom-rear corner (paper, Section 3). -->
      <body name="upper_arm" pos="0.32 0 0.18">
        <joint name="shoulder" class="arm_joint" range="-4 35"/>
        <!-- Upper arm 34 cm (paper), 0.15 kg (not given by the paper). -->
        <geom name="upper_arm" class="link" fromto="0 0 0 0.34 0 0" mass="0.15"/>
        <body name="forearm" pos="0.34 0 0">
          <joint name="elbow" class="arm_joint" range="-120 10"/>
          <!-- Forearm 20 cm (paper), 0.08 kg (not given by the paper). -->
          <geom name="forearm" class="link" fromto="0 0 0 0.2 0 0" mass="0.08"/>
          <!-- Tip centre = forearm end (the paper's tip point). -->
          <geom name="tip" class="tip" pos="0.2 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <intvelocity name="shoulder" class="servo" joint="shoulder"/>
    <intvelocity name="elbow" class="servo" joint="elbow"/>
  </actuator>

  <sensor>
    <jointpos name="shoulder_angle" joint="shoulder"/>
    <jointpos name="elbow_angle" joint="elbow"/>
  </sensor>

  <keyframe>
    <!-- Mid-range start (s_0 = [0, 0, 1]): shoulder 15.5 deg, elbow -55 deg, written in radians
         (0.2705260340591211 = 15.5 deg, -0.9599310885968813 = -55 deg) because keyframes are not
         converted by angle="degree". act = the servo targets at the same angles. Body on the
         floor (root_z = 0 puts the box bottom at z = 0; the tip is in the air). -->
    <key name="home" qpos="0 0 0 0.2705260340591211 -0.9599310885968813"
      act="0.2705260340591211 -0.9599310885968813"/>
  </keyframe>
</mujoco>
