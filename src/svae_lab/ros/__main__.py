"""python -m svae_lab.ros _bundle:=BUNDLE [...]: the detector node (see svae_lab.ros.node)."""

from svae_lab.ros.node import main

if __name__ == "__main__":
    main()
