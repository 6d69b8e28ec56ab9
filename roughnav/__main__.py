"""``python -m roughnav``."""

import sys

from roughnav.cli import main

sys.exit(main())
