<!-- Stanford Pupper v3, gaitpref's own model, written from the figures of
     shared/reference/pupper-v3.md (its sources: the robot's description package,
     pupper_v3_description/description/mujoco_xml/
     pupper_v3_complete.mjx.position.no_body.self_collision.two_iterations.xml, the file the
     robot's training names as its MJX model, and the URDF pupper_v3.edited.urdf).

     Same kinematic tree, joint axes, ranges, zero positions, masses, centres of mass and
     inertias as the robot's; joints and actuators named and ordered as the robot's
     (leg_front_r_1 ... leg_back_l_3; legs FR, FL, BR, BL; per leg _1 hip pitch, _2 abduction
     whose axis follows _1, _3 knee). qpos[7:] are the robot's joint angles (no `ref`): the zero
     pose is the robot's zero pose; the default pose is [0.26, 0, -0.52, -0.26, 0, 0.52] x 2.
     Frame: x forward, y left, z up; the base origin lies in the plane of the hip axes.

     Differences from the robot's file, each on purpose:
     - visual geoms are primitives (capsules, cylinders, a box), not the STL meshes: they
       carry no mass and no collision there either (density 0, contype 0);
     - a base box collider (the robot's variants with a body collider use these figures) that
       touches the floor only: a falling robot lands on its body instead of sinking through the
       floor, so falls look and end as they would; it never touches the legs and, standing or
       walking, is 0.12 m above the floor, so it changes nothing before a fall;
     - touch sensors on the foot sites (site spheres of radius 0.023 around the 0.01995 foot)
       for foot contacts, and a following camera. -->
<mujoco model="pupper_v3">
  <compiler angle="radian" autolimits="true"/>
  <!-- the robot's training settings: Euler (eulerdamp off), Newton with 2 iterations, pyramidal
       cone, impratio 10, 4 ms; see robot/README.md for what was measured against other solvers -->
  <option timestep="0.004" integrator="Euler" cone="pyramidal" impratio="10" iterations="2"
          ls_iterations="5" tolerance="1e-8">
    <flag eulerdamp="disable"/>
  </option>
  <size memory="2M"/>
  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.5 0.5 0.5" diffuse="0.6 0.6 0.6" specular="0 0 0"/>
  </visual>
  <default>
    <!-- each joint axis is its body's local z through the body origin -->
    <joint type="hinge" axis="0 0 1" armature="0.0016" damping="0.01" frictionloss="0.125"/>
    <!-- the robot's servo as its training models it: tau = kp ctrl - kp q - kd qdot, kp 5,
         kd 0.25 in the bias (not joint damping), clamped to +-3 N m; no ctrlrange -->
    <general biastype="affine" gainprm="5 0 0" biasprm="0 -5 -0.25" forcerange="-3 3"/>
    <geom condim="3" contype="0" conaffinity="0"/>
    <default class="leg"/>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" density="0"/>
    </default>
    <!-- leg colliders: the robot's class "collision" (legs also collide with each other) -->
    <default class="collision">
      <geom contype="1" conaffinity="1" group="3" solimp="0.015 1 0.031" friction="0.8 0.02 0.01"
            rgba="0.3 0.3 0.32 1"/>
      <default class="foot">
        <geom rgba="0.1 0.1 0.1 1"/>
      </default>
    </default>
    <default class="foot_site">
      <site type="sphere" size="0.023" rgba="0 0 0 0"/>
    </default>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256"
             rgb1="0.55 0.6 0.65" rgb2="0.45 0.5 0.55" mark="edge" markrgb="0.3 0.35 0.4"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0"/>
  </asset>
  <worldbody>
    <light name="sun" directional="true" pos="0 0 3" dir="0 0.3 -1" castshadow="false"/>
    <!-- MuJoCo's default floor friction (1, 0.005, 0.0001) and solimp, as the robot's file;
         conaffinity 3 also accepts the base box (contype 2) -->
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" rgba="1 1 1 1"
          contype="1" conaffinity="3"/>
    <body name="base_link" pos="0 0 0.16">
      <freejoint name="world_to_body"/>
      <inertial pos="0.025 0 0.015" quat="0 0.677807 0 0.73524" mass="1.506"
                diaginertia="0.00854071 0.0085 0.00235929"/>
      <camera name="track" mode="trackcom" pos="0.25 -0.75 0.25" xyaxes="0.95 0.31 0 -0.08 0.25 0.97"/>
      <geom name="base_box" type="box" size="0.129715 0.04507 0.06379" pos="0.02146 0 0.03345"
            contype="2" conaffinity="0" group="1" density="0" rgba="0.95 0.55 0.15 1"/>
      <geom class="visual" type="box" size="0.02 0.03 0.012" pos="0.13 0 0.06" rgba="0.15 0.15 0.15 1"/>
      <site name="body_imu_site" pos="0.09 0 0.032"/>
      <body name="leg_front_r_1" pos="0.075 -0.0835 0" quat="0.7071068 0.7071068 0 0">
        <joint name="leg_front_r_1" class="leg" range="-1.22 2.51"/>
        <inertial pos="0 0 0" mass="0.18" diaginertia="7.4e-05 5.8e-05 4.8e-05"/>
        <geom class="visual" type="cylinder" size="0.024 0.014" rgba="0.2 0.2 0.22 1"/>
        <body name="leg_front_r_2" quat="0.7071068 0 -0.7071068 0">
          <joint name="leg_front_r_2" class="leg" range="-0.42 3.14"/>
          <inertial pos="0 -0.0334 0.05419" quat="0.903877 0.427791 0 0" mass="0.186"
                    diaginertia="0.000113 9.74951e-05 4.65049e-05"/>
          <geom class="visual" type="capsule" size="0.011" fromto="0 0 0 0 -0.0494 0.0685" rgba="0.85 0.85 0.88 1"/>
          <geom name="leg_front_r_2_knee" class="collision" type="sphere" size="0.025" pos="0 -0.0494 0.0685"/>
          <body name="leg_front_r_3" pos="0 -0.0494 0.0685" quat="0.7071068 0 0.7071068 0">
            <joint name="leg_front_r_3" class="leg" range="-2.79 0.71"/>
            <inertial pos="0.03866 -0.03585 0.01833" quat="0.270598 0.653281 -0.270598 0.653281" mass="0.05" diaginertia="7.7e-05 7.55e-05 5.5e-06"/>
            <geom class="visual" type="capsule" size="0.008" fromto="0 0 0 0.06231 -0.06216 0.018" rgba="0.3 0.3 0.32 1"/>
            <geom name="leg_front_r_3_foot" class="foot" type="sphere" size="0.01995" pos="0.06231 -0.06216 0.018"/>
            <site name="leg_front_r_3_foot_site" class="foot_site" pos="0.06231 -0.06216 0.018"/>
          </body>
        </body>
      </body>
      <body name="leg_front_l_1" pos="0.075 0.0835 0" quat="0.7071068 -0.7071068 0 0">
        <joint name="leg_front_l_1" class="leg" range="-2.51 1.22"/>
        <inertial pos="0 0 0" mass="0.18" diaginertia="7.4e-05 5.8e-05 4.8e-05"/>
        <geom class="visual" type="cylinder" size="0.024 0.014" rgba="0.2 0.2 0.22 1"/>
        <body name="leg_front_l_2" quat="0 0.7071068 0 -0.7071068">
          <joint name="leg_front_l_2" class="leg" range="-3.14 0.42"/>
          <inertial pos="0 -0.0334 0.05419" quat="0.903877 0.427791 0 0" mass="0.186"
                    diaginertia="0.000113 9.74951e-05 4.65049e-05"/>
          <geom class="visual" type="capsule" size="0.011" fromto="0 0 0 0 -0.0494 0.0685" rgba="0.85 0.85 0.88 1"/>
          <geom name="leg_front_l_2_knee" class="collision" type="sphere" size="0.025" pos="0 -0.0494 0.0685"/>
          <body name="leg_front_l_3" pos="0 -0.0494 0.0685" quat="0 -0.7071068 0 0.7071068">
            <joint name="leg_front_l_3" class="leg" range="-0.71 2.79"/>
            <inertial pos="0.03866 0.03585 0.01833" quat="0.653281 0.270598 -0.653281 0.270598" mass="0.05" diaginertia="7.7e-05 7.55e-05 5.5e-06"/>
            <geom class="visual" type="capsule" size="0.008" fromto="0 0 0 0.06231 0.06216 0.018" rgba="0.3 0.3 0.32 1"/>
            <geom name="leg_front_l_3_foot" class="foot" type="sphere" size="0.01995" pos="0.06231 0.06216 0.018"/>
            <site name="leg_front_l_3_foot_site" class="foot_site" pos="0.06231 0.06216 0.018"/>
          </body>
        </body>
      </body>
      <body name="leg_back_r_1" pos="-0.075 -0.0725 0" quat="0.7071068 0.7071068 0 0">
        <joint name="leg_back_r_1" class="leg" range="-1.22 2.51"/>
        <inertial pos="0 0 0" mass="0.18" diaginertia="7.4e-05 5.8e-05 4.8e-05"/>
        <geom class="visual" type="cylinder" size="0.024 0.014" rgba="0.2 0.2 0.22 1"/>
        <body name="leg_back_r_2" quat="0.7071068 0 -0.7071068 0">
          <joint name="leg_back_r_2" class="leg" range="-0.42 3.14"/>
          <inertial pos="0 -0.0334 0.05419" quat="0.903877 0.427791 0 0" mass="0.186"
                    diaginertia="0.000113 9.74951e-05 4.65049e-05"/>
          <geom class="visual" type="capsule" size="0.011" fromto="0 0 0 0 -0.0494 0.0685" rgba="0.85 0.85 0.88 1"/>
          <geom name="leg_back_r_2_knee" class="collision" type="sphere" size="0.025" pos="0 -0.0494 0.0685"/>
          <body name="leg_back_r_3" pos="0 -0.0494 0.0685" quat="0.7071068 0 0.7071068 0">
            <joint name="leg_back_r_3" class="leg" range="-2.79 0.71"/>
            <inertial pos="0.03866 -0.03585 0.01833" quat="0.270598 0.653281 -0.270598 0.653281" mass="0.05" diaginertia="7.7e-05 7.55e-05 5.5e-06"/>
            <geom class="visual" type="capsule" size="0.008" fromto="0 0 0 0.06231 -0.06216 0.018" rgba="0.3 0.3 0.32 1"/>
            <geom name="leg_back_r_3_foot" class="foot" type="sphere" size="0.01995" pos="0.06231 -0.06216 0.018"/>
            <site name="leg_back_r_3_foot_site" class="foot_site" pos="0.06231 -0.06216 0.018"/>
          </body>
        </body>
      </body>
      <body name="leg_back_l_1" pos="-0.075 0.0725 0" quat="0.7071068 -0.7071068 0 0">
        <joint name="leg_back_l_1" class="leg" range="-2.51 1.22"/>
        <inertial pos="0 0 0" mass="0.18" diaginertia="7.4e-05 5.8e-05 4.8e-05"/>
        <geom class="visual" type="cylinder" size="0.024 0.014" rgba="0.2 0.2 0.22 1"/>
        <body name="leg_back_l_2" quat="0 0.7071068 0 -0.7071068">
          <joint name="leg_back_l_2" class="leg" range="-3.14 0.42"/>
          <inertial pos="0 -0.0334 0.05419" quat="0.903877 0.427791 0 0" mass="0.186"
                    diaginertia="0.000113 9.74951e-05 4.65049e-05"/>
          <geom class="visual" type="capsule" size="0.011" fromto="0 0 0 0 -0.0494 0.0685" rgba="0.85 0.85 0.88 1"/>
          <geom name="leg_back_l_2_knee" class="collision" type="sphere" size="0.025" pos="0 -0.0494 0.0685"/>
          <body name="leg_back_l_3" pos="0 -0.0494 0.0685" quat="0 -0.7071068 0 0.7071068">
            <joint name="leg_back_l_3" class="leg" range="-0.71 2.79"/>
            <inertial pos="0.03866 0.03585 0.01833" quat="0.653281 0.270598 -0.653281 0.270598" mass="0.05" diaginertia="7.7e-05 7.55e-05 5.5e-06"/>
            <geom class="visual" type="capsule" size="0.008" fromto="0 0 0 0.06231 0.06216 0.018" rgba="0.3 0.3 0.32 1"/>
            <geom name="leg_back_l_3_foot" class="foot" type="sphere" size="0.01995" pos="0.06231 0.06216 0.018"/>
            <site name="leg_back_l_3_foot_site" class="foot_site" pos="0.06231 0.06216 0.018"/>
          </body>
        </body>
      </body>

    </body>
  </worldbody>
  <keyframe>
    <!-- standing in the default pose, feet just touching (base origin 0.1614 m up) -->
    <key name="home" qpos="0 0 0.1614 1 0 0 0  0.26 0 -0.52  -0.26 0 0.52  0.26 0 -0.52  -0.26 0 0.52"
         ctrl="0.26 0 -0.52  -0.26 0 0.52  0.26 0 -0.52  -0.26 0 0.52"/>
  </keyframe>
  <actuator>
    <general name="leg_front_r_1" joint="leg_front_r_1"/>
    <general name="leg_front_r_2" joint="leg_front_r_2"/>
    <general name="leg_front_r_3" joint="leg_front_r_3"/>
    <general name="leg_front_l_1" joint="leg_front_l_1"/>
    <general name="leg_front_l_2" joint="leg_front_l_2"/>
    <general name="leg_front_l_3" joint="leg_front_l_3"/>
    <general name="leg_back_r_1" joint="leg_back_r_1"/>
    <general name="leg_back_r_2" joint="leg_back_r_2"/>
    <general name="leg_back_r_3" joint="leg_back_r_3"/>
    <general name="leg_back_l_1" joint="leg_back_l_1"/>
    <general name="leg_back_l_2" joint="leg_back_l_2"/>
    <general name="leg_back_l_3" joint="leg_back_l_3"/>
  </actuator>
  <sensor>
    <touch name="leg_front_r_3_touch" site="leg_front_r_3_foot_site"/>
    <touch name="leg_front_l_3_touch" site="leg_front_l_3_foot_site"/>
    <touch name="leg_back_r_3_touch" site="leg_back_r_3_foot_site"/>
    <touch name="leg_back_l_3_touch" site="leg_back_l_3_foot_site"/>
  </sensor>
</mujoco>
