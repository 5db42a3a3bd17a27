"""``python -m aeromanip ...``: the command line of :mod:`aeromanip.cli`."""

import sys

from aeromanip.cli import main

sys.exit(main())
