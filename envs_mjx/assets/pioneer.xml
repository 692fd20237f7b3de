<!-- The Pioneer 2-DX sized differential-drive robot of GoalTask and KickBall, included inside <worldbody>.
     A planar base (slide x, slide y, hinge yaw) driven by body-frame velocity servos: "drive" (forward speed),
     "turn" (yaw rate) and "grip", a stiff lateral servo held at 0 that stands in for tyre grip. Measured faster
     than rolling hinge wheels under MJX and within 2% of ideal diff-drive motion (envs_mjx/diff_drive.py).
     The frame origin is the wheel-axle midpoint, the centre a diff-drive turns about; the chassis sits 0.1 behind.
     The four bumper spheres fill the chassis' corners and are what meets the walls: MJX's box-plane contact keeps
     only the corners within 1 mm of the deepest one, so a box turned by a few mrad touched a wall at one edge and,
     at full speed, went 1.85 m through it; a sphere-plane contact is exact, and a plane meets a box at a corner. -->
<mujoco>
  <body name="robot" pos="0 0 0">
    <joint name="root_x" type="slide" axis="1 0 0" limited="false" damping="0"/>
    <joint name="root_y" type="slide" axis="0 1 0" limited="false" damping="0"/>
    <joint name="root_yaw" type="hinge" axis="0 0 1" limited="false" damping="0"/>
    <site name="base" pos="0 0 0" size="0.02"/>
    <geom name="chassis" type="box" pos="-0.1 0 0.135" size="0.2225 0.1385 0.085" mass="5.67" rgba="0.8 0.2 0.1 1"/>
    <geom name="bumper_rear_left" class="visual" type="sphere" pos="-0.3025 0.1185 0.135" size="0.02" rgba="0.8 0.2 0.1 1"/>
    <geom name="bumper_rear_right" class="visual" type="sphere" pos="-0.3025 -0.1185 0.135" size="0.02" rgba="0.8 0.2 0.1 1"/>
    <geom name="bumper_front_left" class="visual" type="sphere" pos="0.1025 0.1185 0.135" size="0.02" rgba="0.8 0.2 0.1 1"/>
    <geom name="bumper_front_right" class="visual" type="sphere" pos="0.1025 -0.1185 0.135" size="0.02" rgba="0.8 0.2 0.1 1"/>
    <geom name="wheel_left" class="visual" type="cylinder" pos="0 0.17 0.11" euler="1.5708 0 0" size="0.11 0.02"/>
    <geom name="wheel_right" class="visual" type="cylinder" pos="0 -0.17 0.11" euler="1.5708 0 0" size="0.11 0.02"/>
    <geom name="caster" class="visual" type="sphere" pos="-0.28 0 0.04" size="0.04"/>
    <geom name="heading" class="visual" type="box" pos="0.1 0 0.225" size="0.03 0.01 0.005" rgba="1 1 1 1"/>
  </body>
</mujoco>
