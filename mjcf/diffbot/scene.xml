<!-- diffbot on a flat floor. Contact/solver options: see README.md
     ("Contacts"); diffbot_mj.robot.build_model() overrides timestep and
     integrator per run. -->
<mujoco model="diffbot scene">
  <include file="diffbot.xml"/>

  <!-- gravity: Params.g = 9.81 (not in the paper).
       Elliptic friction cones, impratio 100: MuJoCo's friction is soft
       (micro-slip proportional to force); the paper assumes rolling without
       slip. impratio 100 makes friction 100x stiffer than the normal
       direction. noslip post-processing was measured to change nothing here
       (it cannot remove the curvature slip, see README.md) and is off. -->
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81" cone="elliptic" impratio="100"
          noslip_iterations="0" tolerance="1e-12" iterations="100"/>

  <statistic center="0 0 0.05" extent="0.6"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="120" elevation="-25"/>
  </visual>

  <asset>
    <texture type="2d" name="grid" builtin="checker" mark="edge" rgb1="0.85 0.85 0.85" rgb2="0.75 0.75 0.75"
             markrgb="0.5 0.5 0.5" width="300" height="300"/>
    <material name="grid" texture="grid" texrepeat="20 20" texuniform="true" reflectance="0.05"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 3" dir="0 0 -1" directional="true"/>
    <!-- The floor: the only geom with contype 1. -->
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="1" condim="3"
          friction="1 0 0"/>
    <!-- Top-down camera (the paper's figures are top views). -->
    <camera name="top" pos="0 0.3 3" xyaxes="1 0 0 0 1 0" fovy="45"/>
  </worldbody>

  <!-- Chase camera: fixed position, always looking at the chassis. -->
  <worldbody>
    <camera name="chase" mode="targetbody" target="chassis" pos="-0.8 -0.8 0.5"/>
  </worldbody>
</mujoco>
