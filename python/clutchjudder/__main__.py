"""``python -m clutchjudder``: the command line (see :mod:`clutchjudder.cli`)."""

import sys

from .cli import main

sys.exit(main())
