"""A pool initializer that marks, in ``$QPGUIDE_TEST_ARMED``, each worker that armed its
end with the parent (:func:`qpguide.studies.runner._worker_init` has returned)."""

from __future__ import annotations

import os
from pathlib import Path

from qpguide.studies import runner

_arm = runner._worker_init


def worker_init(parent: int) -> None:
    """Arm the worker's end with its parent, then leave ``<pid>`` in the marks folder."""
    _arm(parent)
    (Path(os.environ["QPGUIDE_TEST_ARMED"]) / str(os.getpid())).touch()


def main() -> int:
    """``qpguide`` with :func:`worker_init` as the pool's initializer."""
    from qpguide.cli import main as cli_main

    runner._worker_init = worker_init
    return cli_main()
