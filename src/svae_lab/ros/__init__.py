"""ROS 1 side of svae_lab: the detector node (`python -m svae_lab.ros`), the bridge that lets
the project's venv import the system's rospy (`python -m svae_lab.ros.bridge`), and the node's
transport-free core (`core.py`, `stream.py`), which the ROS 2 node (`svae_lab.ros2`) shares."""
