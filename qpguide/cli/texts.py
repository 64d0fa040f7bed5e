"""Texts the help of several verbs shares: the exit statuses, and what ``--scheduler`` says
about trusting a Dask scheduler (``docs/guide/trust.md``)."""

from __future__ import annotations

__all__ = ["EXIT_CODES", "SCHEDULER_HELP"]

EXIT_CODES = ("exit status 1 if some run failed or for an internal error, 2 for bad input "
              "(a study, model or option error, a damaged or hostile results folder, a file "
              "that cannot be read or written), 3 if a worker process died (rerun to "
              "resume, or with --jobs 1 to find the run), 130 if interrupted.")
"""The exit statuses, as the help of the verbs gives them."""

SCHEDULER_HELP = ("Dask's protocol unpickles the data the scheduler and its workers send, "
                  "so a scheduler can run any code in this process: give only the address "
                  "of a cluster you trust as you trust your own code (docs/guide/trust.md)")
"""What ``--scheduler`` of ``run`` and ``tune`` says about trusting a scheduler."""
