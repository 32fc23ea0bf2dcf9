<!--
  Kairos-like mobile manipulator for cocarry. Units: m, kg, s, rad.

  * Omnidirectional base (SUMMIT-XL STEEL class, 1.0 x 0.7 x 0.5 m, 120 kg) on planar joints
    base_x, base_y (world axes) and base_yaw, driven by velocity actuators (|v| <= 1 m/s,
    |yaw rate| <= 1.5 rad/s). Their gains kv stand for the drives' velocity loops and give every
    axis the same bandwidth kv / inertia (about 630 rad/s). A P-only loop lets a disturbance
    torque through as a velocity error torque / kv, so the yaw gain is high: the human's pull
    must not turn the base off its command.
  * UR16e arm with the real DH kinematics (d1 0.1807, a2 -0.4784, a3 -0.36, d4 0.17415,
    d5 0.11985, d6 0.11655 m): every link body sits in its standard-DH frame, so the joint
    axis is the body's local z. The arm base is turned 180 deg about z, as on a real UR
    (ROS base_link vs base), so shoulder_pan = 0 points the arm forward (+x).
    Link masses from the UR16e description (7.369, 10.45, 4.321, 2.18, 2.033, 0.907 kg).
  * Position servos (UR servoj-like): to command a joint velocity qdot_des integrate q_des and
    send ctrl = q_des + (kv / kp) qdot_des (kv / kp = 0.02 s on every joint). The servos are
    stiff because a load F at the far end of the carried rod deflects them by F L / kp, which
    the ACI reads as deformation of a rigid object. Gravity of the arm links is compensated
    through the actuators (actuatorgravcomp), so zero velocity holds still.
  * An F/T sensor (site ft_site, sensors ft_force / ft_torque) between the flange and a
    0.5 kg hand (SoftHand class). The hand body is not gravity-compensated: the sensor
    reads its weight, as a real wrist sensor does. Sites: ee (the TCP the whole-body
    controller tracks) and grasp (where the object is held, x-axis along the object),
    coincident, aligned with the world frame at the home posture.

  Every gain, and what was measured to choose it: docs/calibration.md.
-->
<mujoco model="kairos">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="kairos">
      <geom contype="0" conaffinity="0"/>
      <default class="visual">
        <geom type="capsule" group="2" density="0" contype="0" conaffinity="0"/>
      </default>
      <default class="collision">
        <geom group="3" contype="2" conaffinity="1" rgba="0.5 0.5 0.5 0.3"/>
      </default>
      <default class="base_planar">
        <joint damping="10" armature="5"/>
        <velocity kv="100000" forcerange="-3000 3000" ctrlrange="-1 1"/>
      </default>
      <default class="base_yaw">
        <joint damping="5" armature="2"/>
        <velocity kv="18000" forcerange="-1000 1000" ctrlrange="-1.5 1.5"/>
      </default>
      <default class="ur_size4">
        <joint axis="0 0 1" range="-6.2832 6.2832" armature="1" damping="2" actuatorgravcomp="true"/>
        <position kp="20000" kv="400" forcerange="-330 330" ctrlrange="-6.2832 6.2832"/>
        <default class="ur_elbow">
          <joint range="-3.1416 3.1416"/>
          <position ctrlrange="-3.1416 3.1416"/>
        </default>
      </default>
      <default class="ur_size2">
        <joint axis="0 0 1" range="-6.2832 6.2832" armature="0.5" damping="1" actuatorgravcomp="true"/>
        <position kp="16000" kv="320" forcerange="-54 54" ctrlrange="-6.2832 6.2832"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="base_grey" rgba="0.27 0.29 0.31 1"/>
    <material name="base_yellow" rgba="0.93 0.71 0.13 1"/>
    <material name="wheel" rgba="0.08 0.08 0.08 1"/>
    <material name="ur_blue" rgba="0.49 0.68 0.80 1"/>
    <material name="ur_grey" rgba="0.82 0.83 0.84 1"/>
    <material name="ur_black" rgba="0.15 0.15 0.15 1"/>
    <material name="ft_silver" rgba="0.7 0.7 0.72 1"/>
    <material name="hand_dark" rgba="0.12 0.12 0.13 1"/>
  </asset>

  <worldbody>
    <body name="base" childclass="kairos">
      <joint name="base_x" class="base_planar" type="slide" axis="1 0 0"/>
      <joint name="base_y" class="base_planar" type="slide" axis="0 1 0"/>
      <joint name="base_yaw" class="base_yaw" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0.33" mass="120" diaginertia="6.9 12.5 14.9"/>
      <site name="base_center" pos="0 0 0" size="0.02" rgba="1 1 0 1" group="4"/>
      <!-- chassis: 1.0 x 0.7 x 0.5 m, bottom 8 cm above the floor -->
      <geom name="chassis" type="box" size="0.5 0.35 0.22" pos="0 0 0.30" class="visual" material="base_grey"/>
      <geom name="chassis_top" type="box" size="0.48 0.33 0.02" pos="0 0 0.53" class="visual" material="base_yellow"/>
      <geom name="bumper_front" type="box" size="0.02 0.33 0.05" pos="0.51 0 0.16" class="visual" material="base_yellow"/>
      <geom name="bumper_back" type="box" size="0.02 0.33 0.05" pos="-0.51 0 0.16" class="visual" material="base_yellow"/>
      <geom name="wheel_fl" type="cylinder" size="0.125 0.05" pos="0.32 0.36 0.125" zaxis="0 1 0" class="visual" material="wheel"/>
      <geom name="wheel_fr" type="cylinder" size="0.125 0.05" pos="0.32 -0.36 0.125" zaxis="0 1 0" class="visual" material="wheel"/>
      <geom name="wheel_rl" type="cylinder" size="0.125 0.05" pos="-0.32 0.36 0.125" zaxis="0 1 0" class="visual" material="wheel"/>
      <geom name="wheel_rr" type="cylinder" size="0.125 0.05" pos="-0.32 -0.36 0.125" zaxis="0 1 0" class="visual" material="wheel"/>
      <geom name="chassis_collision" type="box" size="0.5 0.35 0.23" pos="0 0 0.31" class="collision"/>
      <!-- arm mount: pedestal on the front of the top plate -->
      <geom name="pedestal" type="cylinder" size="0.09 0.03" pos="0.3 0 0.58" class="visual" material="base_grey"/>

      <body name="ur_base" pos="0.3 0 0.61" quat="0 0 0 1">
        <inertial pos="0 0 0.03" mass="4.0" diaginertia="0.0061 0.0061 0.011"/>
        <geom name="ur_base_vis" type="cylinder" size="0.075 0.045" pos="0 0 0.045" class="visual" material="ur_grey"/>

        <body name="shoulder_link" gravcomp="1">
          <joint name="shoulder_pan" class="ur_size4"/>
          <inertial pos="0 0 0.12" mass="7.369" diaginertia="0.0311 0.0311 0.0207"/>
          <geom type="cylinder" size="0.075 0.05" pos="0 0 0.13" class="visual" material="ur_blue"/>
          <geom type="cylinder" size="0.078 0.01" pos="0 0 0.075" class="visual" material="ur_black"/>
          <geom type="capsule" size="0.075" fromto="0 0 0.09 0 0 0.15" class="collision"/>

          <body name="upper_arm_link" gravcomp="1" pos="0 0 0.1807" quat="0.70710678 0.70710678 0 0">
            <joint name="shoulder_lift" class="ur_size4"/>
            <inertial pos="-0.2392 0 0.176" mass="10.45" diaginertia="0.0284 0.2150 0.2150"/>
            <geom type="cylinder" size="0.077 0.075" pos="0 0 0.1" class="visual" material="ur_blue"/>
            <geom type="capsule" size="0.06" fromto="-0.03 0 0.176 -0.445 0 0.176" class="visual" material="ur_grey"/>
            <geom type="cylinder" size="0.066 0.075" pos="-0.4784 0 0.115" class="visual" material="ur_blue"/>
            <geom type="capsule" size="0.065" fromto="-0.03 0 0.176 -0.445 0 0.176" class="collision"/>

            <body name="forearm_link" gravcomp="1" pos="-0.4784 0 0">
              <joint name="elbow" class="ur_elbow"/>
              <inertial pos="-0.18 0 0.04" mass="4.321" diaginertia="0.0053 0.0521 0.0521"/>
              <geom type="capsule" size="0.045" fromto="-0.04 0 0.04 -0.33 0 0.04" class="visual" material="ur_grey"/>
              <geom type="cylinder" size="0.05 0.06" pos="-0.36 0 0.1" class="visual" material="ur_blue"/>
              <geom type="capsule" size="0.05" fromto="-0.04 0 0.04 -0.33 0 0.04" class="collision"/>

              <body name="wrist_1_link" gravcomp="1" pos="-0.36 0 0">
                <joint name="wrist_1" class="ur_size2"/>
                <inertial pos="0 0 0.14" mass="2.18" diaginertia="0.0028 0.0028 0.0025"/>
                <geom type="cylinder" size="0.05 0.06" pos="0 0 0.155" class="visual" material="ur_blue"/>
                <geom type="capsule" size="0.05" fromto="0 0 0.11 0 0 0.2" class="collision"/>

                <body name="wrist_2_link" gravcomp="1" pos="0 0 0.17415" quat="0.70710678 0.70710678 0 0">
                  <joint name="wrist_2" class="ur_size2"/>
                  <inertial pos="0 0 0.1" mass="2.033" diaginertia="0.0025 0.0025 0.0023"/>
                  <geom type="cylinder" size="0.05 0.055" pos="0 0 0.09" class="visual" material="ur_blue"/>
                  <geom type="capsule" size="0.05" fromto="0 0 0.04 0 0 0.14" class="collision"/>

                  <body name="wrist_3_link" gravcomp="1" pos="0 0 0.11985" quat="0.70710678 -0.70710678 0 0">
                    <joint name="wrist_3" class="ur_size2"/>
                    <inertial pos="0 0 0.09" mass="0.907" diaginertia="0.0006 0.0006 0.0009"/>
                    <geom type="cylinder" size="0.05 0.02" pos="0 0 0.085" class="visual" material="ur_blue"/>
                    <geom type="cylinder" size="0.04 0.006" pos="0 0 0.11" class="visual" material="ur_black"/>
                    <site name="flange" pos="0 0 0.11655" size="0.01" group="4"/>

                    <!-- 6-axis F/T sensor housing (0.04 m, 0.3 kg) on the flange. -->
                    <body name="ft_sensor" gravcomp="1" pos="0 0 0.11655">
                      <inertial pos="0 0 0.02" mass="0.3" diaginertia="0.00015 0.00015 0.00024"/>
                      <geom type="cylinder" size="0.045 0.02" pos="0 0 0.02" class="visual" material="ft_silver"/>

                      <!-- Hand (SoftHand class, 0.5 kg). The sensor measures what the flange side
                           exerts on this subtree, expressed in ft_site. -->
                      <body name="hand" pos="0 0 0.04">
                        <inertial pos="0 0 0.07" mass="0.5" diaginertia="0.0012 0.0012 0.0006"/>
                        <site name="ft_site" pos="0 0 0" size="0.012" rgba="0.9 0.2 0.2 1" group="4"/>
                        <geom type="box" size="0.045 0.06 0.05" pos="0 0 0.05" class="visual" material="hand_dark"/>
                        <geom type="capsule" size="0.016" fromto="0.035 0.05 0.1 0.035 0.05 0.155" class="visual" material="hand_dark"/>
                        <geom type="capsule" size="0.016" fromto="-0.035 0.05 0.1 -0.035 0.05 0.155" class="visual" material="hand_dark"/>
                        <geom type="capsule" size="0.016" fromto="0.035 -0.05 0.1 0.035 -0.05 0.155" class="visual" material="hand_dark"/>
                        <geom type="capsule" size="0.016" fromto="-0.035 -0.05 0.1 -0.035 -0.05 0.155" class="visual" material="hand_dark"/>
                        <geom type="box" size="0.05 0.07 0.055" pos="0 0 0.06" class="collision"/>
                        <!-- Tool z points out of the flange; ee/grasp frames are turned by pi about
                             x so that they coincide with the world frame at the home posture
                             (tool pointing down, object along +x). -->
                        <site name="ee" pos="0 0 0.15" quat="0 1 0 0" size="0.015" rgba="0.2 0.9 0.2 1" group="4"/>
                        <site name="grasp" pos="0 0 0.15" quat="0 1 0 0" size="0.01" rgba="0.2 0.2 0.9 1" group="4"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="base_x" joint="base_x" class="base_planar"/>
    <velocity name="base_y" joint="base_y" class="base_planar"/>
    <velocity name="base_yaw" joint="base_yaw" class="base_yaw"/>
    <position name="shoulder_pan" joint="shoulder_pan" class="ur_size4"/>
    <position name="shoulder_lift" joint="shoulder_lift" class="ur_size4"/>
    <position name="elbow" joint="elbow" class="ur_elbow"/>
    <position name="wrist_1" joint="wrist_1" class="ur_size2"/>
    <position name="wrist_2" joint="wrist_2" class="ur_size2"/>
    <position name="wrist_3" joint="wrist_3" class="ur_size2"/>
  </actuator>

  <keyframe>
    <!-- Carrying posture (q_def): elbow up, tool pointing down, ee at (0.95, 0, 1.0) m with
         the ee/grasp frames aligned with the world frame. -->
    <key name="home" qpos="0 0 0 -0.271237 -1.247918 1.074351 -1.397229 -1.570796 -1.842033" ctrl="0 0 0 -0.271237 -1.247918 1.074351 -1.397229 -1.570796 -1.842033"/>
  </keyframe>

  <sensor>
    <force name="ft_force" site="ft_site"/>
    <torque name="ft_torque" site="ft_site"/>
  </sensor>
</mujoco>
