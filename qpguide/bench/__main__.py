"""``python -m qpguide.bench`` is ``qpguide bench``."""

import sys

from qpguide.cli import main

sys.exit(main(["bench", *sys.argv[1:]]))
