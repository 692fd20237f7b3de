<!-- Servos of pioneer.xml, included at the top level. ctrl: drive = forward speed (m/s), turn = yaw rate (rad/s),
     grip = lateral speed, always 0. Gains give a time constant of under 0.006 s (mass 5.67 kg, yaw inertia 0.13); stiff, so that the load of a turn or a push barely bends
     the commanded motion. implicitfast integrates their damping implicitly, which keeps them stable at the 12.5 ms step
     (and at 25 ms, where they made every contact too soft: envs_mjx/diff_drive.py). -->
<mujoco>
  <actuator>
    <velocity name="drive" site="base" gear="1 0 0 0 0 0" kv="1000"/>
    <velocity name="grip" site="base" gear="0 1 0 0 0 0" kv="10000"/>
    <velocity name="turn" site="base" gear="0 0 0 0 0 1" kv="100"/>
  </actuator>
</mujoco>
