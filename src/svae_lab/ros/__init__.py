"""ROS 1 side of svae_lab: the detector node (`python -m svae_lab.ros`) and the bridge that lets
the project's venv import the system's rospy (`python -m svae_lab.ros.bridge`)."""
