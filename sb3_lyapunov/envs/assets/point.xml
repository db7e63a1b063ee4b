<!-- Point robot of the CPO paper's PointCircle task (after rllab's point.xml): a sphere with an
     "arrow" box showing its heading, moved kinematically (slide joints x, y and a hinge about z).
     No actuators: PointCircleEnv sets qpos directly and calls mj_forward. -->
<mujoco model="point">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="0.02"/>
  <visual>
    <global offwidth="480" offheight="480"/>
  </visual>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.8 0.6 0.4 1"/>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="40 40" reflectance="0.1"/>
  </asset>
  <worldbody>
    <light directional="true" pos="0 0 50" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="40 40 0.1" material="grid"/>
    <body name="torso" pos="0 0 0">
      <camera name="track" mode="trackcom" pos="0 -30 30" xyaxes="1 0 0 0 0.707 0.707"/>
      <joint name="ballx" type="slide" axis="1 0 0"/>
      <joint name="bally" type="slide" axis="0 1 0"/>
      <joint name="rot" type="hinge" axis="0 0 1"/>
      <geom name="pointbody" type="sphere" size="0.5" pos="0 0 0.5"/>
      <geom name="pointarrow" type="box" size="0.5 0.1 0.1" pos="0.6 0 0.5"/>
    </body>
  </worldbody>
</mujoco>
