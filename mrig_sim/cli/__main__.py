"""``python -m mrig_sim.cli``."""

import sys

from .main import main

sys.exit(main())
