<!-- Scene for the planar 3-link arm: floor, lights, top-down camera, static obstacle, reference markers.
     Obstacle and markers below are the defaults of testbed.arm.reference / testbed.scenarios; testbed.runner.plant
     moves them per scenario with mujoco.MjSpec. Where every number comes from: README.md. -->
<mujoco model="arm3 scene">
  <include file="arm3.xml"/>

  <statistic center="0.55 0 0.1" extent="1.2"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <quality shadowsize="0"/>
    <global offwidth="1280" offheight="960"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.92 0.92 0.92" rgb2="0.85 0.85 0.87" width="512" height="512"/>
    <material name="floor" texture="grid" texrepeat="8 8" reflectance="0"/>
  </asset>

  <default>
    <default class="ref_marker">
      <site type="sphere" size="0.006" rgba="0.1 0.5 0.1 0.8" group="1"/>
    </default>
  </default>

  <worldbody>
    <light name="top_light" pos="0.55 0 3" dir="0 0 -1" directional="true" castshadow="false"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="floor" contype="0" conaffinity="0" group="2"/>
    <camera name="top" pos="0.55 0 2.0" xyaxes="1 0 0 0 1 0" fovy="45"/>

    <!-- Static obstacle: radius R_o = 0.15 m (Table I). Visual only: the barrier, not contact, keeps the arm out. -->
    <body name="obstacle" pos="1.0763 0.2263 0.1">
      <geom name="obstacle_visual" type="cylinder" size="0.15 0.1" rgba="0.8 0.2 0.2 0.9" contype="0" conaffinity="0" group="2"/>
      <!-- Safety ring R_o + d_s = 0.20 m (d_s = 0.05 m, Table I). -->
      <geom name="safety_ring" type="cylinder" size="0.2 0.001" pos="0 0 -0.098" rgba="1 0.6 0.1 0.35" contype="0" conaffinity="0" group="2"/>
      <site name="obstacle_centre" size="0.01" rgba="0.2 0 0 1" group="2"/>
    </body>

    <body name="reference_path">
      <site name="ref_00" class="ref_marker" pos="1.0000 0.0000 0.1"/>
      <site name="ref_01" class="ref_marker" pos="0.9977 0.0260 0.1"/>
      <site name="ref_02" class="ref_marker" pos="0.9910 0.0513 0.1"/>
      <site name="ref_03" class="ref_marker" pos="0.9799 0.0750 0.1"/>
      <site name="ref_04" class="ref_marker" pos="0.9649 0.0964 0.1"/>
      <site name="ref_05" class="ref_marker" pos="0.9464 0.1149 0.1"/>
      <site name="ref_06" class="ref_marker" pos="0.9250 0.1299 0.1"/>
      <site name="ref_07" class="ref_marker" pos="0.9013 0.1410 0.1"/>
      <site name="ref_08" class="ref_marker" pos="0.8760 0.1477 0.1"/>
      <site name="ref_09" class="ref_marker" pos="0.8500 0.1500 0.1"/>
      <site name="ref_10" class="ref_marker" pos="0.8240 0.1477 0.1"/>
      <site name="ref_11" class="ref_marker" pos="0.7987 0.1410 0.1"/>
      <site name="ref_12" class="ref_marker" pos="0.7750 0.1299 0.1"/>
      <site name="ref_13" class="ref_marker" pos="0.7536 0.1149 0.1"/>
      <site name="ref_14" class="ref_marker" pos="0.7351 0.0964 0.1"/>
      <site name="ref_15" class="ref_marker" pos="0.7201 0.0750 0.1"/>
      <site name="ref_16" class="ref_marker" pos="0.7090 0.0513 0.1"/>
      <site name="ref_17" class="ref_marker" pos="0.7023 0.0260 0.1"/>
      <site name="ref_18" class="ref_marker" pos="0.7000 0.0000 0.1"/>
      <site name="ref_19" class="ref_marker" pos="0.7023 -0.0260 0.1"/>
      <site name="ref_20" class="ref_marker" pos="0.7090 -0.0513 0.1"/>
      <site name="ref_21" class="ref_marker" pos="0.7201 -0.0750 0.1"/>
      <site name="ref_22" class="ref_marker" pos="0.7351 -0.0964 0.1"/>
      <site name="ref_23" class="ref_marker" pos="0.7536 -0.1149 0.1"/>
      <site name="ref_24" class="ref_marker" pos="0.7750 -0.1299 0.1"/>
      <site name="ref_25" class="ref_marker" pos="0.7987 -0.1410 0.1"/>
      <site name="ref_26" class="ref_marker" pos="0.8240 -0.1477 0.1"/>
      <site name="ref_27" class="ref_marker" pos="0.8500 -0.1500 0.1"/>
      <site name="ref_28" class="ref_marker" pos="0.8760 -0.1477 0.1"/>
      <site name="ref_29" class="ref_marker" pos="0.9013 -0.1410 0.1"/>
      <site name="ref_30" class="ref_marker" pos="0.9250 -0.1299 0.1"/>
      <site name="ref_31" class="ref_marker" pos="0.9464 -0.1149 0.1"/>
      <site name="ref_32" class="ref_marker" pos="0.9649 -0.0964 0.1"/>
      <site name="ref_33" class="ref_marker" pos="0.9799 -0.0750 0.1"/>
      <site name="ref_34" class="ref_marker" pos="0.9910 -0.0513 0.1"/>
      <site name="ref_35" class="ref_marker" pos="0.9977 -0.0260 0.1"/>
    </body>
  </worldbody>
</mujoco>
