"""Several problems side by side: each runner call holds one batch of every problem.

Every search runs in its own thread; the calling thread waits for a batch from each
unfinished one and evaluates them in one runner call (so Ctrl-C reaches the runner).
Each search is deterministic on its own, so the merge does not change the result.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

__all__ = ["run_side_by_side", "AbortedError"]

R = TypeVar("R")
Evaluate = Callable[[list[Any]], list[Any]]


class AbortedError(Exception):
    """Raised inside a search whose batch will never be evaluated (another one failed)."""


class _Exchange:
    def __init__(self, n: int) -> None:
        self.cond = threading.Condition()
        self.active = n
        self.waiting: list[tuple[list[Any], dict[str, Any]]] = []
        self.aborted = False

    def submit(self, requests: list[Any]) -> list[Any]:
        slot: dict[str, Any] = {"done": False, "result": None}
        with self.cond:
            if self.aborted:
                raise AbortedError
            self.waiting.append((requests, slot))
            self.cond.notify_all()
            while not slot["done"] and not self.aborted:
                self.cond.wait()
            if not slot["done"]:
                raise AbortedError
        return list(slot["result"])

    def finished(self) -> None:
        with self.cond:
            self.active -= 1
            self.cond.notify_all()


def run_side_by_side(solvers: Sequence[Callable[[Evaluate], R]], evaluate: Evaluate
                     ) -> list[R]:
    """Run every ``solver(submit)`` in its own thread; ``submit(requests)`` is served by
    ``evaluate`` on the merged requests of all waiting solvers, in this thread.

    Returns the solvers' results in order; re-raises the first exception of a
    solver, or of ``evaluate`` (after stopping the other solvers).
    """
    if len(solvers) == 1:
        return [solvers[0](evaluate)]
    ex = _Exchange(len(solvers))
    results: list[Any] = [None] * len(solvers)
    errors: list[BaseException | None] = [None] * len(solvers)

    def work(i: int) -> None:
        try:
            results[i] = solvers[i](ex.submit)
        except AbortedError:
            pass
        except BaseException as exc:  # handed to the calling thread
            errors[i] = exc
        finally:
            ex.finished()

    threads = [threading.Thread(target=work, args=(i,), daemon=True,
                                name=f"qpguide-design-{i}") for i in range(len(solvers))]
    for t in threads:
        t.start()
    try:
        while True:
            with ex.cond:
                while ex.active and len(ex.waiting) < ex.active:
                    ex.cond.wait()
                if not ex.active:
                    break
                batch, ex.waiting = ex.waiting, []
            merged = [r for requests, _ in batch for r in requests]
            out = evaluate(merged) if merged else []
            with ex.cond:
                i = 0
                for requests, slot in batch:
                    slot["result"] = out[i:i + len(requests)]
                    slot["done"] = True
                    i += len(requests)
                ex.cond.notify_all()
    except BaseException:
        with ex.cond:
            ex.aborted = True
            ex.cond.notify_all()
        for t in threads:
            t.join()
        raise
    for t in threads:
        t.join()
    for e in errors:
        if e is not None:
            raise e
    return results
