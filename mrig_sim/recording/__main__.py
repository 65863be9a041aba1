"""``python -m mrig_sim.recording BAG_DIR...``: recover bags whose writer was killed."""

import sys

from .recover import main

sys.exit(main())
