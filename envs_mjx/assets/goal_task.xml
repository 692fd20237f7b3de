<!-- GoalTask: drive the differential-drive robot to a goal among 5 static distractors (paper Section 4).
     The goal and the distractors are mocap bodies, placed at every reset; walls on three sides (none on +x).
     Only robot-wall and robot-distractor contacts exist, listed as explicit pairs, frictionless (condim 1: one
     constraint row per contact instead of four). -->
<mujoco model="goal_task">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.025" gravity="0 0 -9.81" integrator="implicitfast" iterations="4" ls_iterations="4">
    <flag eulerdamp="disable"/>
  </option>
  <default>
    <geom contype="0" conaffinity="0" friction="0.5 0.005 0.0001" solref="0.05 1"/>
    <default class="visual"><geom density="0" rgba="0.15 0.15 0.15 1"/></default>
    <default class="wall"><geom type="plane" rgba="0.6 0.6 0.7 1"/></default>
    <default class="distractor"><geom type="sphere" size="0.15" pos="0 0 0.15" rgba="0.2 0.4 0.9 1"/></default>
  </default>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light diffuse=".7 .7 .7" pos="0 0 12" dir="0 0 -1" directional="true"/>
    <camera name="overview" pos="0 -9 11" xyaxes="1 0 0 0 0.77 0.64"/>
    <geom name="floor" type="plane" size="6 6 0.1" rgba="0.85 0.85 0.8 1"/>
    <geom name="wall_back" class="wall" pos="-5.7 0 0.5" zaxis="1 0 0" size="0.5 5.7 0.1"/>
    <geom name="wall_left" class="wall" pos="0 5.7 0.5" zaxis="0 -1 0" size="5.7 0.5 0.1"/>
    <geom name="wall_right" class="wall" pos="0 -5.7 0.5" zaxis="0 1 0" size="5.7 0.5 0.1"/>
    <include file="pioneer.xml"/>
    <body name="goal" mocap="true" pos="3 0 0">
      <geom name="goal" class="visual" type="cylinder" size="0.5 0.005" rgba="0.1 0.8 0.1 0.5"/>
    </body>
    <body name="distractor0" mocap="true" pos="0 2 0"><geom name="distractor0" class="distractor"/></body>
    <body name="distractor1" mocap="true" pos="0 3 0"><geom name="distractor1" class="distractor"/></body>
    <body name="distractor2" mocap="true" pos="0 4 0"><geom name="distractor2" class="distractor"/></body>
    <body name="distractor3" mocap="true" pos="0 -2 0"><geom name="distractor3" class="distractor"/></body>
    <body name="distractor4" mocap="true" pos="0 -3 0"><geom name="distractor4" class="distractor"/></body>
  </worldbody>
  <contact>
    <include file="pioneer_wall_pairs.xml"/>
    <pair geom1="chassis" geom2="distractor0" condim="1"/>
    <pair geom1="chassis" geom2="distractor1" condim="1"/>
    <pair geom1="chassis" geom2="distractor2" condim="1"/>
    <pair geom1="chassis" geom2="distractor3" condim="1"/>
    <pair geom1="chassis" geom2="distractor4" condim="1"/>
  </contact>
  <include file="pioneer_actuators.xml"/>
</mujoco>
