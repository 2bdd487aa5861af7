<!-- Stanford Pupper v3, gaitpref's own model.
     Built from public figures (see shared/reference/facts.md): masses, hip positions, link
     lengths, joint ranges, default pose, kp 5 / kd 0.25 / +-3 Nm servos, armature 0.0016,
     joint damping 0.01, timestep 0.004 s (50 Hz control = 5 substeps).
     Frame: x forward, y left, z up. Legs ordered FR, FL, RR, RL.
     Geometry is written in the default pose (abduction +-0.26, hip 0, knee -+0.52): each joint's
     `ref` is its default angle, so qpos0 is the default pose with the foot 0.14 m under the hip,
     knees pointing back. Collision is primitives only: base box, knee and foot spheres. -->
<mujoco model="pupper_v3">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.004" integrator="implicitfast" cone="pyramidal"/>
  <size memory="2M"/>
  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.5 0.5 0.5" diffuse="0.6 0.6 0.6" specular="0 0 0"/>
  </visual>
  <default>
    <joint damping="0.01" armature="0.0016" frictionloss="0"/>
    <position kp="5" kv="0.25" forcerange="-3 3" inheritrange="1"/>
    <default class="servo">
      <position kp="5" kv="0.25" forcerange="-3 3" inheritrange="1"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" density="0"/>
    </default>
    <default class="collision">
      <geom contype="0" conaffinity="1" group="3" density="0" rgba="0.3 0.3 0.32 1"/>
    </default>
    <default class="foot">
      <geom contype="0" conaffinity="1" group="3" density="0" friction="1.0 0.005 0.0001"
            condim="3" rgba="0.1 0.1 0.1 1"/>
    </default>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256"
             rgb1="0.55 0.6 0.65" rgb2="0.45 0.5 0.55" mark="edge" markrgb="0.3 0.35 0.4"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0"/>
  </asset>
  <worldbody>
    <light name="sun" directional="true" pos="0 0 3" dir="0 0.3 -1" castshadow="false"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" rgba="1 1 1 1"
          contype="1" conaffinity="0" condim="3" friction="1.0 0.005 0.0001"/>
    <body name="base" pos="0 0 0.16">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="1.5" diaginertia="0.00306 0.00946 0.0105"/>
      <camera name="track" mode="trackcom" pos="0.25 -0.75 0.25" xyaxes="0.95 0.31 0 -0.08 0.25 0.97"/>
      <geom name="base" class="collision" type="box" size="0.130 0.064 0.045" rgba="0.95 0.55 0.15 1" group="1"/>
      <geom class="visual" type="box" size="0.03 0.04 0.01" pos="0.12 0 0.05" rgba="0.15 0.15 0.15 1"/>
      <site name="imu" pos="0 0 0"/>
      <body name="FR_abduction" pos="0.075 -0.0835 0">
        <joint name="FR_abduction" axis="1 0 0" ref="0.26" range="-1.22 2.51"/>
        <inertial pos="0 0 0" mass="0.18" diaginertia="4.5e-5 4.5e-5 4.5e-5"/>
        <geom class="visual" type="cylinder" size="0.022 0.012" euler="1.5708 0 0" rgba="0.2 0.2 0.22 1"/>
        <body name="FR_upper" pos="0 0 0">
          <joint name="FR_hip" axis="0 1 0" range="-0.42 3.14"/>
          <inertial pos="-0.0178 0 -0.0238" mass="0.19" diaginertia="1.2e-4 1.2e-4 2e-5"/>
          <geom class="visual" type="capsule" size="0.011" fromto="0 0 0 -0.0508 0 -0.0681" rgba="0.85 0.85 0.88 1"/>
          <geom name="FR_knee" class="collision" type="sphere" size="0.025" pos="-0.0508 0 -0.0681"/>
          <body name="FR_lower" pos="-0.0508 0 -0.0681">
            <joint name="FR_knee" axis="0 1 0" ref="-0.52" range="-2.79 0.71"/>
            <inertial pos="0.0254 0 -0.0360" mass="0.05" diaginertia="3.3e-5 3.3e-5 2e-6"/>
            <geom class="visual" type="capsule" size="0.008" fromto="0 0 0 0.0508 0 -0.0719" rgba="0.3 0.3 0.32 1"/>
            <geom name="FR_foot" class="foot" type="sphere" size="0.02" pos="0.0508 0 -0.0719"/>
            <site name="FR_foot" type="sphere" size="0.023" pos="0.0508 0 -0.0719" rgba="0 0 0 0"/>
          </body>
        </body>
      </body>
      <body name="FL_abduction" pos="0.075 0.0835 0">
        <joint name="FL_abduction" axis="1 0 0" ref="-0.26" range="-2.51 1.22"/>
        <inertial pos="0 0 0" mass="0.18" diaginertia="4.5e-5 4.5e-5 4.5e-5"/>
        <geom class="visual" type="cylinder" size="0.022 0.012" euler="1.5708 0 0" rgba="0.2 0.2 0.22 1"/>
        <body name="FL_upper" pos="0 0 0">
          <joint name="FL_hip" axis="0 -1 0" range="-3.14 0.42"/>
          <inertial pos="-0.0178 0 -0.0238" mass="0.19" diaginertia="1.2e-4 1.2e-4 2e-5"/>
          <geom class="visual" type="capsule" size="0.011" fromto="0 0 0 -0.0508 0 -0.0681" rgba="0.85 0.85 0.88 1"/>
          <geom name="FL_knee" class="collision" type="sphere" size="0.025" pos="-0.0508 0 -0.0681"/>
          <body name="FL_lower" pos="-0.0508 0 -0.0681">
            <joint name="FL_knee" axis="0 -1 0" ref="0.52" range="-0.71 2.79"/>
            <inertial pos="0.0254 0 -0.0360" mass="0.05" diaginertia="3.3e-5 3.3e-5 2e-6"/>
            <geom class="visual" type="capsule" size="0.008" fromto="0 0 0 0.0508 0 -0.0719" rgba="0.3 0.3 0.32 1"/>
            <geom name="FL_foot" class="foot" type="sphere" size="0.02" pos="0.0508 0 -0.0719"/>
            <site name="FL_foot" type="sphere" size="0.023" pos="0.0508 0 -0.0719" rgba="0 0 0 0"/>
          </body>
        </body>
      </body>
      <body name="RR_abduction" pos="-0.075 -0.0725 0">
        <joint name="RR_abduction" axis="1 0 0" ref="0.26" range="-1.22 2.51"/>
        <inertial pos="0 0 0" mass="0.18" diaginertia="4.5e-5 4.5e-5 4.5e-5"/>
        <geom class="visual" type="cylinder" size="0.022 0.012" euler="1.5708 0 0" rgba="0.2 0.2 0.22 1"/>
        <body name="RR_upper" pos="0 0 0">
          <joint name="RR_hip" axis="0 1 0" range="-0.42 3.14"/>
          <inertial pos="-0.0178 0 -0.0238" mass="0.19" diaginertia="1.2e-4 1.2e-4 2e-5"/>
          <geom class="visual" type="capsule" size="0.011" fromto="0 0 0 -0.0508 0 -0.0681" rgba="0.85 0.85 0.88 1"/>
          <geom name="RR_knee" class="collision" type="sphere" size="0.025" pos="-0.0508 0 -0.0681"/>
          <body name="RR_lower" pos="-0.0508 0 -0.0681">
            <joint name="RR_knee" axis="0 1 0" ref="-0.52" range="-2.79 0.71"/>
            <inertial pos="0.0254 0 -0.0360" mass="0.05" diaginertia="3.3e-5 3.3e-5 2e-6"/>
            <geom class="visual" type="capsule" size="0.008" fromto="0 0 0 0.0508 0 -0.0719" rgba="0.3 0.3 0.32 1"/>
            <geom name="RR_foot" class="foot" type="sphere" size="0.02" pos="0.0508 0 -0.0719"/>
            <site name="RR_foot" type="sphere" size="0.023" pos="0.0508 0 -0.0719" rgba="0 0 0 0"/>
          </body>
        </body>
      </body>
      <body name="RL_abduction" pos="-0.075 0.0725 0">
        <joint name="RL_abduction" axis="1 0 0" ref="-0.26" range="-2.51 1.22"/>
        <inertial pos="0 0 0" mass="0.18" diaginertia="4.5e-5 4.5e-5 4.5e-5"/>
        <geom class="visual" type="cylinder" size="0.022 0.012" euler="1.5708 0 0" rgba="0.2 0.2 0.22 1"/>
        <body name="RL_upper" pos="0 0 0">
          <joint name="RL_hip" axis="0 -1 0" range="-3.14 0.42"/>
          <inertial pos="-0.0178 0 -0.0238" mass="0.19" diaginertia="1.2e-4 1.2e-4 2e-5"/>
          <geom class="visual" type="capsule" size="0.011" fromto="0 0 0 -0.0508 0 -0.0681" rgba="0.85 0.85 0.88 1"/>
          <geom name="RL_knee" class="collision" type="sphere" size="0.025" pos="-0.0508 0 -0.0681"/>
          <body name="RL_lower" pos="-0.0508 0 -0.0681">
            <joint name="RL_knee" axis="0 -1 0" ref="0.52" range="-0.71 2.79"/>
            <inertial pos="0.0254 0 -0.0360" mass="0.05" diaginertia="3.3e-5 3.3e-5 2e-6"/>
            <geom class="visual" type="capsule" size="0.008" fromto="0 0 0 0.0508 0 -0.0719" rgba="0.3 0.3 0.32 1"/>
            <geom name="RL_foot" class="foot" type="sphere" size="0.02" pos="0.0508 0 -0.0719"/>
            <site name="RL_foot" type="sphere" size="0.023" pos="0.0508 0 -0.0719" rgba="0 0 0 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="FR_abduction" joint="FR_abduction" class="servo"/>
    <position name="FR_hip" joint="FR_hip" class="servo"/>
    <position name="FR_knee" joint="FR_knee" class="servo"/>
    <position name="FL_abduction" joint="FL_abduction" class="servo"/>
    <position name="FL_hip" joint="FL_hip" class="servo"/>
    <position name="FL_knee" joint="FL_knee" class="servo"/>
    <position name="RR_abduction" joint="RR_abduction" class="servo"/>
    <position name="RR_hip" joint="RR_hip" class="servo"/>
    <position name="RR_knee" joint="RR_knee" class="servo"/>
    <position name="RL_abduction" joint="RL_abduction" class="servo"/>
    <position name="RL_hip" joint="RL_hip" class="servo"/>
    <position name="RL_knee" joint="RL_knee" class="servo"/>
  </actuator>
  <sensor>
    <touch name="FR_touch" site="FR_foot"/>
    <touch name="FL_touch" site="FL_foot"/>
    <touch name="RR_touch" site="RR_foot"/>
    <touch name="RL_touch" site="RL_foot"/>
  </sensor>
</mujoco>
