"""``python -m qpguide`` is the ``qpguide`` command."""

import sys

from qpguide.cli import main

sys.exit(main())
