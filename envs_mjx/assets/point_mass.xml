<!-- A point mass on two slide joints in a plane, driven by two motors, and a goal (a mocap body): the cheapest
     real MJX task, for tests of the training machinery (envs_mjx/point_mass.py). Nothing collides. -->
<mujoco model="point_mass">
  <compiler autolimits="true"/>
  <option timestep="0.02" gravity="0 0 0" integrator="Euler" iterations="1" ls_iterations="1">
    <flag eulerdamp="disable"/>
  </option>
  <default>
    <joint type="slide" damping="1" limited="true" range="-1 1"/>
    <geom contype="0" conaffinity="0"/>
    <motor ctrlrange="-1 1" ctrllimited="true" gear="2"/>
  </default>
  <worldbody>
    <body name="mass">
      <joint name="x" axis="1 0 0"/>
      <joint name="y" axis="0 1 0"/>
      <geom type="sphere" size="0.05" mass="0.1"/>
      <site name="tip" size="0.01"/>
    </body>
    <body name="goal" mocap="true"><geom type="sphere" size="0.02" rgba="0.9 0.2 0.2 1"/></body>
  </worldbody>
  <actuator><motor joint="x"/><motor joint="y"/></actuator>
</mujoco>
