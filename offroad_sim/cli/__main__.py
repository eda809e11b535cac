"""``python -m offroad_sim.cli``: the ``offroad-sim`` command."""

import sys

from offroad_sim.cli import main

sys.exit(main())
