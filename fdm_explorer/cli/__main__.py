"""``python -m fdm_explorer.cli ...``: the ``fdm-explorer`` console script."""

import sys

from fdm_explorer.cli import console_main

sys.exit(console_main())
