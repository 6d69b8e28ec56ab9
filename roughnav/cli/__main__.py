"""``python -m roughnav.cli``."""

import sys

from roughnav.cli import main

sys.exit(main())
