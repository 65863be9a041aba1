"""``python -m mrig_sim.node --ros-args ...``: run the ``mrig_gyro`` node."""

import sys

if __name__ == "__main__":
    from .main import main

    sys.exit(main())
