"""python -m svae_lab.ros2 --ros-args -p bundle:=BUNDLE [...]: the detector node (ros2/node.py)."""

import sys

from svae_lab.ros2.node import main

if __name__ == "__main__":
    sys.exit(main())
