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
  activation is the joint *target*. One control step of 0.4 s = 80 substeps of 5 ms: a 0.3 s
  ramp with constant ctrl (rad/s) that moves the target by a_i (12 deg + eps_i), then a 0.1 s
  hold with ctrl = 0 in which the joint settles on its target. actlimited + inheritrange clip
  the target to the joint range inside MuJoCo, so no Python runs per substep.
-->
<mujoco model="crawler">
  <!-- autolimits: a range implies limited="true". Keyframe qpos/act are NOT converted by
       angle="degree" (they stay in radians), neither are ctrlrange/actrange; joint ranges are. -->
  <compiler angle="degree" autolimits="true"/>

  <!-- timestep 5 ms: 80 substeps per 0.4 s control step (~0.4 ms of CPU per control step).
       integrator="Euler" (semi-implicit), NOT implicitfast/implicit: those integrate the servo
       damping kv after the contact solve, so the gripping tip crept back and forth by ~11 % of
       the body's travel in the gait (net 0.7-2.3 %); with Euler it is ~1 % (net < 0.8 %),
       measured as in tests/test_mujoco_model.py. Euler treats kv explicitly, so it is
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
        <default class="root_x">
          <joint type="slide" axis="1 0 0"/>
        </default>
        <default class="root_z">
          <joint type="slide" axis="0 0 1"/>
        </default>
        <!-- Pitch about the bottom-rear edge (the torso origin), positive = nose up. -->
        <default class="root_pitch">
          <joint type="hinge" axis="0 -1 0"/>
        </default>
      </default>

      <!-- Arm hinges about -y: positive angle = raising (see header). Ranges from the paper. -->
      <default class="arm_joint">
        <joint type="hinge" axis="0 -1 0"/>
        <default class="shoulder">
          <joint range="-4 35"/>
        </default>
        <default class="elbow">
          <joint range="-120 10"/>
        </default>
      </default>

      <!-- Servo: torque = kp (act - q) - kv qdot, act integrates ctrl (rad/s) and is clipped to
           the joint range (inheritrange="1" copies the compiled joint range, in radians, into
           actrange; a literal actrange would not be converted from degrees).
           kp = 300 N m/rad: the joint ends each control step within ~0.3 deg of its target, and
           the arm's weight sags it only ~0.12 deg at home (s_0 within 0.01 of [0, 0]).
           dampratio="1": critically damped about the reflected inertia, no overshoot.
           ctrlrange +-2 rad/s covers the largest ramp rate, 16 deg / 0.3 s = 0.93 rad/s;
           forcerange +-30 N m is never reached in the gait (a safety bound only). -->
      <default class="servo">
        <intvelocity kp="300" dampratio="1" inheritrange="1" ctrlrange="-2 2"
          forcerange="-30 30"/>
      </default>

      <!-- Body: a 40 x 20 x 20 cm box (length: spec.BODY_LENGTH_CM), 1 kg (mass not given by
           the paper; a heavier body loads the tip more and increased both tip slip and
           tracking error). The box itself does not collide: the model is planar, so the body
           can only touch the floor along its bottom-rear and bottom-front edges; a 1 cm sphere
           on each edge (at y = 0) gives that contact with 2 contact points instead of the
           box's 4, which made each substep ~8 % cheaper. -->
      <default class="body">
        <geom type="box" size="0.2 0.1 0.1" contype="0" conaffinity="0" mass="1"
          rgba="0.8 0.6 0.3 1"/>
      </default>
      <!-- Friction 0.1 = the floor's (see floor). Hidden (group 3) in renders. -->
      <default class="body_edge">
        <geom type="sphere" size="0.01" contype="1" conaffinity="0" friction="0.1 0.005 0.0001"
          mass="0" group="3" rgba="0.8 0.6 0.3 1"/>
      </default>

      <!-- Arm links: visual/inertial only (contype = conaffinity = 0), so the upper arm may pass
           through the front of the body and never touches the floor. Lengths from the paper;
           masses not given by the paper (light, so the arm's weight barely sags the servos). -->
      <default class="link">
        <geom type="capsule" size="0.012" contype="0" conaffinity="0" rgba="0.3 0.5 0.8 1"/>
        <default class="upper_arm">
          <geom fromto="0 0 0 0.34 0 0" mass="0.15"/>
        </default>
        <default class="forearm">
          <geom fromto="0 0 0 0.2 0 0" mass="0.08"/>
        </default>
      </default>
      <!-- Tip: the only arm geom that collides (with the floor only: the body edges have
           conaffinity 0). friction 2 so that it grips: MuJoCo takes the MAX of the two geoms'
           friction at equal priority, so tip-floor = 2 and body-floor = 0.1. -->
      <default class="tip">
        <geom type="sphere" size="0.015" contype="1" conaffinity="0" friction="2 0.005 0.0001"
          mass="0.01" rgba="0.9 0.2 0.2 1"/>
      </default>
    </default>

    <!-- Floor: friction 0.1 (low). It must stay low: friction combines by MAX, so a
         high-friction floor would also make the body stick. The tip's friction 2 grips. -->
    <default class="floor">
      <geom type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="1"
        friction="0.1 0.005 0.0001"/>
    </default>
    <!-- Side views, looking along +y and slightly down. -->
    <default class="side_view">
      <camera xyaxes="1 0 0 0 0.2 1"/>
    </default>
    <default class="sun">
      <light directional="true" dir="0 0.3 -1" diffuse="0.8 0.8 0.8"/>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.15 0.25 0.35" rgb2="0.35 0.45 0.55"
      width="512" height="512" mark="edge" markrgb="0.6 0.6 0.6"/>
    <!-- Checker squares ~0.2 m wide in renders (half the body's length), so the crawl is
         visible in videos. -->
    <material name="grid" texture="grid" texrepeat="5 5" texuniform="true" reflectance="0.1"/>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.4 0.6 0.8" rgb2="0 0 0"
      width="512" height="512"/>
  </asset>

  <worldbody>
    <light name="sun" class="sun" pos="0 0 4"/>
    <geom name="floor" class="floor"/>
    <!-- Fixed side view of the start area. -->
    <camera name="fixed" class="side_view" pos="0.5 -2.2 0.5"/>

    <!-- Torso frame origin = the body's bottom-rear corner (x forward, z up), on the floor. -->
    <body name="torso" childclass="crawler">
      <!-- Follows the body's centre of mass from the side. -->
      <camera name="tracking" class="side_view" mode="trackcom" pos="0.4 -1.6 0.45"/>
      <joint name="root_x" class="root_x"/>
      <joint name="root_z" class="root_z"/>
      <joint name="root_pitch" class="root_pitch"/>
      <geom name="body" class="body" pos="0.2 0 0.1"/>
      <!-- Contact spheres: bottom at z = 0, 1 cm inside the rear and front faces. -->
      <geom name="body_rear_edge" class="body_edge" pos="0.01 0 0.01"/>
      <geom name="body_front_edge" class="body_edge" pos="0.39 0 0.01"/>

      <!-- Shoulder at (32, 18) cm from the bottom-rear corner (paper, Section 3). -->
      <body name="upper_arm" pos="0.32 0 0.18">
        <joint name="shoulder" class="shoulder"/>
        <geom name="upper_arm" class="upper_arm"/>
        <body name="forearm" pos="0.34 0 0">
          <joint name="elbow" class="elbow"/>
          <geom name="forearm" class="forearm"/>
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
