<!--
  diffbot: the differentially steered robot of Dusek, Honc, Sharma (2011),
  "Dynamic Behaviour of Differentially Steered Mobile Robot".

  Robot only (no floor): include it from scene.xml. Every number below is the
  paper's preset (analytic.PAPER = Tables I and II as printed) or a documented
  modelling choice; see README.md next to this file for the source of each one.
  diffbot_mj.robot.build_model() loads this file through mujoco.MjSpec and
  overwrites every Params-dependent number (masses, inertias, positions,
  armature, damping, gear, gain), so this file is also a correct stand-alone
  model of the PAPER preset with the Table I geometry (l_L = 0.04, l_P = 0.06).

  Frames: the chassis frame has its origin at point B (CoG projected on the
  axle), at axle height r above the ground; x forward (heading h), y left
  (normal n), z up.
-->
<mujoco model="diffbot">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>

  <default>
    <default class="diffbot">
      <!-- Robot geoms never collide with each other: contype 0, conaffinity 1
           (only the floor, contype 1, collides with them). -->
      <geom contype="0" conaffinity="1"/>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" density="0" rgba="0.35 0.35 0.4 1"/>
      </default>
      <default class="collision">
        <!-- stiff contact: solref timeconst 2 dt (MuJoCo's smallest safe value
             at dt = 1 ms; build_model sets 2 dt for other steps), impedance
             0.9999: penetration ~1e-9 m. See README.md "Contacts". -->
        <geom group="3" rgba="0.8 0.2 0.2 0.4" solref="0.002 1" solimp="0.9999 0.9999 0.001 0.5 2"/>
        <default class="wheel">
          <!-- Ideal knife-edge wheel = point contact: a sphere of the wheel
               radius touches the ground exactly below the wheel centre, for any
               spin angle. condim 3: longitudinal + lateral friction, no
               torsional friction (the paper's point contact can pivot).
               friction = Params.mu (not in the paper; see README.md). -->
          <geom type="sphere" size="0.05" condim="3" friction="20 0 0" priority="1"/>
        </default>
        <default class="caster">
          <!-- Caster "with no influence on the chassis motion" (paper, Sec. II):
               a frictionless ball (condim 1 = normal force only). -->
          <geom type="sphere" size="0.015" condim="1" friction="0 0 0" priority="1"/>
        </default>
      </default>
      <default class="wheel_joint">
        <!-- armature = p_G^2 J - I_spin(wheel)   (Table II: J = 0.025, p_G = 25;
               wheel spin inertia 0.5 m_w r^2 = 6.25e-5 is subtracted so that the
               hinge's total inertia is exactly p_G^2 J = 15.625 kg m^2)
             damping  = p_G^2 k_r                (Table II: k_r = 0.002) -->
        <joint type="hinge" axis="0 1 0" armature="15.6249375" damping="1.25"/>
      </default>
      <default class="motor">
        <!-- Callback DC motor (diffbot_mj.motors): activation = armature current
             i [A], act_dot from eq. (11a,b) incl. the shared supply resistance
             R_z (mjcb_act_dyn); force = K i (gainprm = K = 0.1, Table II),
             joint torque = gear * K i with gear = p_G = 25. ctrl = duty u
             (motor gets u U_0 volts). -->
        <general dyntype="user" gaintype="fixed" biastype="none" gainprm="0.1" gear="25"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- Chassis at B, axle height r = 0.05 (Table I, printed as 'R'). -->
    <body name="chassis" childclass="diffbot" pos="0 0 0.05">
      <freejoint name="root"/>
      <!-- Chassis body alone: m - 2 m_w - m_caster = 1.25 - 0.1 - 0.01 = 1.14 kg.
           Its CoG is placed so that the whole robot's CoG T is l_T = 0.02 ahead
           of B on the heading line; its yaw inertia so that the whole robot has
           J_T = 0.55 about T (Table I). Roll/pitch inertia 0.6 Izz: a choice
           (not in the planar paper), see README.md. -->
      <inertial pos="0.021578947368421055 0.0009649122807017543 0" mass="1.14"
                diaginertia="0.32977661789473686 0.32977661789473686 0.5496276964912281"/>
      <site name="B" pos="0 0 0" size="0.006" rgba="1 0.8 0 1" group="1"/>
      <site name="T" pos="0.02 0 0" size="0.005" rgba="1 0 0 1" group="1"/>
      <geom name="chassis_visual" class="visual" type="box" pos="0.02 -0.01 0.015" size="0.04 0.04 0.01"/>

      <!-- Left wheel L: l_L = 0.04 to the left of B (Table I). -->
      <body name="left_wheel" pos="0 0.04 0">
        <joint name="left_wheel_joint" class="wheel_joint"/>
        <!-- m_w = 0.05 kg (a choice, counted inside m); thin disc: spin 0.5 m_w r^2,
             diametral 0.25 m_w r^2. -->
        <inertial pos="0 0 0" mass="0.05" diaginertia="3.125e-05 6.25e-05 3.125e-05"/>
        <geom name="left_wheel_collision" class="wheel"/>
        <geom name="left_wheel_visual" class="visual" type="cylinder" size="0.05 0.006" quat="0.7071067811865476 0.7071067811865476 0 0"
              rgba="0.1 0.1 0.1 1"/>
      </body>

      <!-- Right wheel P: l_P = 0.06 to the right of B (Table I). -->
      <body name="right_wheel" pos="0 -0.06 0">
        <joint name="right_wheel_joint" class="wheel_joint"/>
        <inertial pos="0 0 0" mass="0.05" diaginertia="3.125e-05 6.25e-05 3.125e-05"/>
        <geom name="right_wheel_collision" class="wheel"/>
        <geom name="right_wheel_visual" class="visual" type="cylinder" size="0.05 0.006" quat="0.7071067811865476 0.7071067811865476 0 0"
              rgba="0.1 0.1 0.1 1"/>
      </body>

      <!-- Caster K: l_K = 0.04 ahead of the axle, on the perpendicular through the
           axle midpoint, i.e. a = (l_P - l_L)/2 = 0.01 to the right of B
           (analytic/geometry.py). Ball radius 0.015 (a choice): its centre sits
           0.015 above the ground, i.e. at z = 0.015 - r in the chassis frame.
           Welded to the chassis (no joint); mass 0.01 kg counted inside m. -->
      <body name="caster" pos="0.04 -0.01 -0.035">
        <inertial pos="0 0 0" mass="0.01" diaginertia="9e-07 9e-07 9e-07"/>
        <geom name="caster_collision" class="caster"/>
        <geom name="caster_visual" class="visual" type="sphere" size="0.015" rgba="0.7 0.7 0.7 1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="left_motor" class="motor" joint="left_wheel_joint"/>
    <general name="right_motor" class="motor" joint="right_wheel_joint"/>
  </actuator>
</mujoco>
