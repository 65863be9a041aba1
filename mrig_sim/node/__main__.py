"""``python -m mrig_sim.node --ros-args ...``: run the ``mrig_gyro`` node."""

import sys

# Guarded: the model-rebuild worker process (multiprocessing "spawn") re-imports the main
# module under another name, and must not start a second node.
if __name__ == "__main__":
    from .main import main

    sys.exit(main())
