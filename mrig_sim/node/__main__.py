"""``python -m mrig_sim.node --ros-args ...``: run the ``mrig_gyro`` node."""

import sys

from .main import main

sys.exit(main())
