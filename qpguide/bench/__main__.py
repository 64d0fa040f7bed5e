"""``python -m qpguide.bench [SECTION ...] [--quick]`` is ``qpguide bench``."""

import sys

from qpguide.bench import main

sys.exit(main(sys.argv[1:]))
