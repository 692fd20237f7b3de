<!-- KickBall: push a ball into a gate at x = -5 with the differential-drive robot, among 3 static distractors.
     The gate faces +x: two posts at y = +-1.05, a crossbar at 0.85 m, side and back nets. The crossbar never meets
     the ball (0.254 m tall) and has no contact. Every contact is an explicit pair (MJX evaluates all candidates).
     Only ball-floor (rolling) and ball-chassis (the kick) keep friction; against walls, posts, nets and distractors
     contacts are frictionless (condim 1: 1 constraint row, not 4): 176 rows become 50, and the physics 1.7x faster
     on 2 CPU cores (9.2k to 15.3k steps/s at batch 256). -->
<mujoco model="kick_ball">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.025" gravity="0 0 -9.81" integrator="implicitfast" iterations="4" ls_iterations="4">
    <flag eulerdamp="disable"/>
  </option>
  <default>
    <geom contype="0" conaffinity="0" friction="0.5 0.005 0.0001" solref="0.05 1"/>
    <default class="visual"><geom density="0" rgba="0.15 0.15 0.15 1"/></default>
    <default class="wall"><geom type="plane" rgba="0.6 0.6 0.7 1"/></default>
    <default class="distractor"><geom type="sphere" size="0.15" pos="0 0 0.15" rgba="0.2 0.4 0.9 1"/></default>
    <default class="net"><geom type="box" rgba="0.9 0.9 0.9 0.6"/></default>
  </default>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light diffuse=".7 .7 .7" pos="0 0 12" dir="0 0 -1" directional="true"/>
    <camera name="overview" pos="-1 -9 11" xyaxes="1 0 0 0 0.77 0.64"/>
    <geom name="floor" type="plane" size="6 6 0.1" rgba="0.85 0.85 0.8 1"/>
    <geom name="wall_back" class="wall" pos="-5.7 0 0.5" zaxis="1 0 0" size="0.5 5.7 0.1"/>
    <geom name="wall_left" class="wall" pos="0 5.7 0.5" zaxis="0 -1 0" size="5.7 0.5 0.1"/>
    <geom name="wall_right" class="wall" pos="0 -5.7 0.5" zaxis="0 1 0" size="5.7 0.5 0.1"/>
    <body name="gate" pos="-5 0 0">
      <geom name="post_left" type="capsule" fromto="0 1.05 0 0 1.05 0.85" size="0.05" rgba="1 1 1 1"/>
      <geom name="post_right" type="capsule" fromto="0 -1.05 0 0 -1.05 0.85" size="0.05" rgba="1 1 1 1"/>
      <geom name="crossbar" class="visual" type="capsule" fromto="0 -1.05 0.85 0 1.05 0.85" size="0.05" rgba="1 1 1 1"/>
      <geom name="net_left" class="net" pos="-0.25 1.1 0.425" size="0.25 0.02 0.425"/>
      <geom name="net_right" class="net" pos="-0.25 -1.1 0.425" size="0.25 0.02 0.425"/>
      <geom name="net_back" class="net" pos="-0.52 0 0.425" size="0.02 1.12 0.425"/>
    </body>
    <include file="pioneer.xml"/>
    <body name="ball" pos="1 0 0.127">
      <freejoint name="ball"/>
      <geom name="ball" type="sphere" size="0.127" mass="0.15" rgba="1 0.9 0.1 1"/>
    </body>
    <body name="distractor0" mocap="true" pos="0 2 0"><geom name="distractor0" class="distractor"/></body>
    <body name="distractor1" mocap="true" pos="0 3 0"><geom name="distractor1" class="distractor"/></body>
    <body name="distractor2" mocap="true" pos="0 -2 0"><geom name="distractor2" class="distractor"/></body>
  </worldbody>
  <contact>
    <pair geom1="ball" geom2="floor" condim="3" friction="1 1 0.005 0.0001 0.0001"/>
    <pair geom1="ball" geom2="chassis"/>
    <pair geom1="ball" geom2="wall_back" condim="1"/>
    <pair geom1="ball" geom2="wall_left" condim="1"/>
    <pair geom1="ball" geom2="wall_right" condim="1"/>
    <pair geom1="ball" geom2="post_left" condim="1"/>
    <pair geom1="ball" geom2="post_right" condim="1"/>
    <pair geom1="ball" geom2="net_left" condim="1"/>
    <pair geom1="ball" geom2="net_right" condim="1"/>
    <pair geom1="ball" geom2="net_back" condim="1"/>
    <pair geom1="ball" geom2="distractor0" condim="1"/>
    <pair geom1="ball" geom2="distractor1" condim="1"/>
    <pair geom1="ball" geom2="distractor2" condim="1"/>
    <include file="pioneer_wall_pairs.xml"/>
    <pair geom1="chassis" geom2="post_left" condim="1"/>
    <pair geom1="chassis" geom2="post_right" condim="1"/>
    <pair geom1="chassis" geom2="net_left" condim="1"/>
    <pair geom1="chassis" geom2="net_right" condim="1"/>
    <pair geom1="chassis" geom2="net_back" condim="1"/>
    <pair geom1="chassis" geom2="distractor0" condim="1"/>
    <pair geom1="chassis" geom2="distractor1" condim="1"/>
    <pair geom1="chassis" geom2="distractor2" condim="1"/>
  </contact>
  <include file="pioneer_actuators.xml"/>
</mujoco>
