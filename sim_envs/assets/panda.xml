<!-- Franka Panda arm from gymnasium-robotics' kitchen_franka assets (Apache-2.0, shipped in the
     gymnasium-robotics wheel). `assets.xml` and `chain.xml` are resolved from the installed package by
     sim_envs/robot.py (passed as `include` files) and the mesh directory is pointed at the installed copy,
     so nothing is downloaded. robot.py then swaps the position servos for torque motors and adds the
     wrist F/T site and the rigid probe tool. -->
<mujoco model="panda">
  <include file="assets.xml"/>
  <worldbody>
    <include file="chain.xml"/>
  </worldbody>
</mujoco>
