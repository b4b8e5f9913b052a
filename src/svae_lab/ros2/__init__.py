"""ROS 2 side of svae_lab: the detector node on Cyclone DDS with ROS 2's names and QoS
(`python -m svae_lab.ros2`), a ROS 2 bag player (`python -m svae_lab.ros2.player`) and the demo
that plays a simulated run to the node and checks it against predict (`make ros2-demo`)."""
