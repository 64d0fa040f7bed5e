"""Running a study: serially, on a process pool, or on a Dask cluster.

:func:`run_study` expands the study, warns about references that violate eqs. (36)-(37),
builds every controller once (a misspelt option fails before the runs), reuses the runs
finished and intact in the results folder and executes the rest. Workers only compute;
this process writes every file, so serial, ``--jobs N`` and Dask give the same folder.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from qpguide.errors import QpguideError, StudyError
from qpguide.references import check_feasibility
from qpguide.results.folder import ModelCopy, ResultsFolder
from qpguide.results.provenance import invocation_record, run_provenance, stored_timing
from qpguide.sim.simulate import simulate
from qpguide.studies.execute import RunOutcome, build_controller, execute_work, plan_work, run_robot
from qpguide.studies.expand import RunSpec, expand, model_assets, robot_model, with_fingerprints
from qpguide.studies.schema import Study
from qpguide.util import provenance
from qpguide.util.workers import end_with_parent

__all__ = ["WorkerDiedError", "WORKER_DIED_EXIT", "StudyOutcome", "run_study", "run_specs",
           "worker_pool", "feasibility_records", "preflight", "study_models", "EXECUTORS",
           "PROGRESS_INTERVAL"]

EXECUTORS = ("serial", "process", "dask")

WORKER_DIED_EXIT = 3
"""Exit status of ``qpguide run`` and ``qpguide tune`` when a worker process died."""


class WorkerDiedError(StudyError):
    """A worker process died (a crash in native code, or the system killing it); the
    finished runs are stored and rerunning resumes."""


PROGRESS_INTERVAL = 5.0
"""Seconds between the progress lines printed when stderr is not a terminal."""


def _worker_init(parent: int) -> None:
    """The study pool's initializer: the worker ends with its parent
    (:func:`qpguide.util.workers.end_with_parent`)."""
    end_with_parent(parent)


@dataclass
class StudyOutcome:
    """Summary of one invocation of :func:`run_study`.

    Attributes
    ----------
    rows : list of dict
        The metrics table (``metrics.csv``), one row per run, in run order.
    executed, skipped, failed : int
        Runs executed now, reused from an earlier invocation, and failed.
    wall_time : float
        [s].
    feasibility : list of dict
        Eqs. (36)-(37) per robot and reference.
    files : list of str
        Table files written.
    """

    rows: list[dict[str, Any]]
    executed: int
    skipped: int
    failed: int
    wall_time: float
    feasibility: list[dict[str, Any]] = field(default_factory=list)
    files: list[str] = field(default_factory=list)


def feasibility_records(study: Study) -> list[dict[str, Any]]:
    """Eqs. (36)-(37) for every robot and reference of ``study`` (heading-independent)."""
    out = []
    for rs in study.robots:
        robot = robot_model(rs.path, rs.overrides)
        for ref in study.references:
            f = check_feasibility(robot, ref.build(robot), study.duration, study.dt)
            out.append({"robot": rs.name, "reference": ref.name,
                        "position_load": f.position_load, "position_time": f.position_time,
                        "heading_load": f.heading_load, "heading_time": f.heading_time,
                        "feasible": f.feasible, "text": f.describe()})
    return out


_USER_MJCF_KEYS = ("mjcf", "wheel_joints", "chassis_body")
"""The ``[contact]`` keys of a user's MJCF model."""


def study_models(study: Study, specs: Sequence[RunSpec]) -> list[ModelCopy]:
    """The robots of ``study`` as its results folder keeps them (:class:`ModelCopy`).

    A user's MJCF is kept only for a robot a MuJoCo plant of ``specs`` simulates, once
    MuJoCo has parsed it; a :class:`StudyError` if it refuses it.
    """
    simulated = {s.robot for s in specs if s.plant.plant == "mujoco"}
    out = []
    for rs in study.robots:
        robot = robot_model(rs.path, rs.overrides)
        assets = model_assets(robot)
        overrides: dict[str, Any] = dict(rs.overrides)
        if assets and rs.name not in simulated:
            assets, overrides = (), _without_user_mjcf(rs.path, overrides)
        elif assets:
            from qpguide.sim.plants.mujoco_model import build_model

            try:
                build_model(robot)
            except QpguideError as exc:
                raise StudyError(f"{study.source}: robot '{rs.name}': {exc}") from None
        out.append(ModelCopy(rs.name, rs.path, overrides, assets))
    return out


def _without_user_mjcf(path: Path, overrides: dict[str, Any]) -> dict[str, Any]:
    """``overrides`` that rebuild the robot of ``path`` without its user MJCF."""
    import tomllib

    with open(path, "rb") as f:
        contact = dict(tomllib.load(f).get("contact", {}))
    rest: dict[str, Any] = {}
    for key, value in overrides.items():
        head, _, tail = key.partition(".")
        if head == "contact" and tail and "." not in tail:
            contact[tail] = value
        elif head != "contact":
            rest[key] = value
    for key in _USER_MJCF_KEYS:
        contact.pop(key, None)
    return {**rest, "contact": contact}


def preflight(study: Study, specs: Sequence[RunSpec]) -> None:
    """Build every controller and step every plant once; a :class:`StudyError` naming the
    field if one refuses its options."""
    src = str(study.source)
    seen_ctrl: set[tuple[str, str]] = set()
    seen_plant: set[tuple[str, str]] = set()
    for spec in specs:
        key = (spec.controller.label, spec.robot)
        if key not in seen_ctrl:
            seen_ctrl.add(key)
            i = _entry_index(study.controllers, spec.controller)
            try:
                build_controller(spec, run_robot(spec))
            except (TypeError, ValueError) as exc:
                raise StudyError(f"{src}: field 'controller[{i}].options': {exc} (fix the "
                                 f"options of controller '{spec.controller.label}')") from None
        if (spec.plant.name, spec.robot) not in seen_plant:
            seen_plant.add((spec.plant.name, spec.robot))
            i = _entry_index(study.plants, spec.plant)
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    robot = run_robot(spec)
                    simulate(robot, build_controller(spec, robot), spec.reference.build(robot),
                             spec.initial.pose, spec.dt, spec.dt, plant=spec.plant.plant,
                             lowlevel=spec.plant.lowlevel, **spec.plant.options)
            except (TypeError, ValueError, ModuleNotFoundError, QpguideError) as exc:
                raise StudyError(f"{src}: field 'plants[{i}]': plant '{spec.plant.name}' "
                                 f"on robot '{spec.robot}': {exc} (fix the plant options, "
                                 "or the robot model the plant needs)") from None


def _entry_index(entries: Sequence[Any], entry: Any) -> int | str:
    """Index of ``entry`` in the study's list, by equality, else by label or name."""
    if entry in entries:
        return list(entries).index(entry)
    key = getattr(entry, "label", None) or getattr(entry, "name", None)
    for i, e in enumerate(entries):
        if (getattr(e, "label", None) or getattr(e, "name", None)) == key:
            return i
    return "?"


Work = Sequence[tuple[RunSpec, ...]]


def _serial(todo: Work, jobs: int, scheduler: str | None) -> Iterator[list[RunOutcome]]:
    for item in todo:
        yield execute_work(item)


def _new_pool(jobs: int) -> Any:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # "spawn": workers start clean (no inherited threads of BLAS, casadi or tqdm).
    # The initializer ends a worker with this process, so a killed study leaves no orphans.
    return ProcessPoolExecutor(max_workers=jobs,
                               mp_context=multiprocessing.get_context("spawn"),
                               initializer=_worker_init, initargs=(os.getpid(),))


@contextlib.contextmanager
def worker_pool(jobs: int) -> Iterator[Any]:
    """``jobs`` worker processes shared by several :func:`run_specs` calls (``pool=``)."""
    if jobs < 1:
        raise StudyError(f"--jobs: must be >= 1, got {jobs}")
    pool = _new_pool(jobs)
    try:
        yield pool
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _process(todo: Work, jobs: int, scheduler: str | None, pool: Any
             ) -> Iterator[list[RunOutcome]]:
    from concurrent.futures import as_completed
    from concurrent.futures.process import BrokenProcessPool

    futures = []
    try:
        futures = [pool.submit(execute_work, item) for item in todo]
        for fut in as_completed(futures):
            yield fut.result()
    except BrokenProcessPool:
        # execute() catches every Python exception, so only a crash in native code
        # (a solver's segfault) or the system killing a worker gets here.
        raise WorkerDiedError("a worker process died (a crash in native code, or out of memory); "
                         "the finished runs are stored: rerun to resume, or rerun with "
                         "--jobs 1 to see which run crashes") from None
    finally:  # a shared pool stays up: only this call's work that has not started goes
        for fut in futures:
            fut.cancel()


def _dask(todo: Work, jobs: int, scheduler: str | None) -> Iterator[list[RunOutcome]]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise StudyError("--executor dask needs the distributed package "
                         "(pip install 'dask[distributed]')") from None
    cluster = None
    if scheduler in (None, "", "local"):
        cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout=30)
        except OSError as exc:
            raise StudyError(f"--scheduler {scheduler}: cannot connect: {exc} (check the "
                             "address of the Dask scheduler, e.g. tcp://host:8786)") from None
    try:
        futures = client.map(execute_work, list(todo), pure=False)
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


_BACKENDS: dict[str, Callable[[Work, int, str | None], Iterator[list[RunOutcome]]]] = {
    "serial": _serial, "dask": _dask,
}


def run_study(study: Study, out: str | Path, *, jobs: int = 1, executor: str = "process",
              scheduler: str | None = None, progress: bool = True, fresh: bool = False,
              on_outcome: Callable[[RunOutcome], None] | None = None) -> StudyOutcome:
    """Run ``study`` into the results folder ``out``.

    Parameters
    ----------
    study : Study
    out : str or Path
        Results folder (created; an existing one is resumed).
    jobs : int
        Worker processes (``executor="process"``; 1 runs in this process) or
        Dask workers of a local cluster.
    executor : {"serial", "process", "dask"}
    scheduler : str, optional
        Dask scheduler address; ``None`` or ``"local"`` starts a local cluster.
        Connect only to a cluster you trust (``docs/guide/trust.md``).
    progress : bool
        Show progress on stderr: tqdm on a terminal, else a line every
        :data:`PROGRESS_INTERVAL` seconds and at the end.
    fresh : bool
        Run every run again, even those finished in ``out``.
    on_outcome : callable, optional
        Called with every stored outcome (for tests and tools).

    Returns
    -------
    StudyOutcome

    Raises
    ------
    StudyError
        Bad arguments, a misspelt option, a results folder that cannot be written
        (before any run starts) or of another format (rebuilt with ``fresh``).
    """
    return run_specs(study, expand(study), out, jobs=jobs, executor=executor,
                     scheduler=scheduler, progress=progress, fresh=fresh,
                     on_outcome=on_outcome)


def run_specs(study: Study, specs: Sequence[RunSpec], out: str | Path, *, jobs: int = 1,
              executor: str = "process", scheduler: str | None = None, progress: bool = True,
              fresh: bool = False, on_outcome: Callable[[RunOutcome], None] | None = None,
              pool: Any = None, summarise: bool = True) -> StudyOutcome:
    """:func:`run_study` of the runs ``specs`` (e.g. a design's candidates).

    ``pool``: a :func:`worker_pool` (``executor="process"``); ``summarise=False`` writes
    no metrics table, ``environment.json`` or ``timing.json``.
    """
    if jobs < 1:
        raise StudyError(f"--jobs: must be >= 1, got {jobs}")
    if executor not in EXECUTORS:
        raise StudyError(f"--executor: unknown value {executor!r}; use one of "
                         f"{', '.join(EXECUTORS)}")
    if executor == "process" and jobs == 1 and pool is None:
        executor = "serial"
    t0 = time.perf_counter()
    specs = with_fingerprints(specs)
    ids = [s.run_id for s in specs]
    if len(set(ids)) != len(ids):
        raise StudyError(f"{study.source}: two runs have the same id; give the entries "
                         "distinct names or labels")
    folder = ResultsFolder(out, rebuild=fresh)
    folder.check_names(ids, [rs.name for rs in study.robots])
    feas = feasibility_records(study)
    for f in feas:
        if not f["feasible"]:
            warnings.warn(f"{study.source}: robot '{f['robot']}', reference "
                          f"'{f['reference']}': {f['text']}; the convergence guarantee of "
                          "the paper does not apply", stacklevel=2)
    models = study_models(study, specs)
    with folder.lock():
        folder.prepare(study.text, models, feas)
        todo = []
        for s in specs:
            if fresh:
                todo.append(s)
                continue
            reuse, problem = folder.check(s.run_id, s.fingerprint())
            if problem is not None:
                warnings.warn(problem, stacklevel=2)
            if not reuse:
                todo.append(s)
        for problem in folder.damaged_packs():
            warnings.warn(problem, stacklevel=2)
        skipped = len(specs) - len(todo)
        if todo:
            preflight(study, todo)
        # read once: every run of this invocation carries the same revision and date
        stamp = run_provenance(provenance.environment(study.seed)) if todo else {}
        failed = 0
        bar = _Progress(study.name, len(specs), skipped, progress)
        try:
            with contextlib.ExitStack() as stack:
                if executor == "process" and pool is None:
                    pool = stack.enter_context(worker_pool(jobs))
                backend = (functools.partial(_process, pool=pool) if executor == "process"
                           else _BACKENDS[executor])
                for outcomes in backend(plan_work(todo, jobs), jobs, scheduler):
                    for outcome in outcomes:
                        outcome.record["provenance"] = stamp
                    folder.store_batch(outcomes)
                    for outcome in outcomes:
                        if outcome.record["status"] != "ok":
                            failed += 1
                        if on_outcome is not None:
                            on_outcome(outcome)
                        bar.update(outcome.record["status"] != "ok")
        finally:
            bar.close()
        rows = folder.table_rows([(s.run_id, s.axes) for s in specs], feas)
        files: list[str] = []
        if summarise:
            with folder.writing("the metrics table and the environment record"):
                files = folder.write_table(rows)
                folder.write_environment(folder.summarise(ids, study.seed))
                previous = stored_timing(folder.timing)
                if todo or not previous:  # else the invocations that computed the runs stay
                    stamp = stamp or run_provenance(provenance.environment(study.seed))
                    counts = {"wall_time": time.perf_counter() - t0, "executor": executor,
                              "jobs": jobs, "runs": len(specs), "executed": len(todo),
                              "skipped": skipped, "failed": failed}
                    folder.write_timing(invocation_record(counts, stamp, previous))
        wall = time.perf_counter() - t0
        return StudyOutcome(rows, len(todo), skipped, failed, wall, feas, files)


def _duration(seconds: float) -> str:
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


class _Progress:
    """Progress on stderr: tqdm on a terminal, else a line every :data:`PROGRESS_INTERVAL` s."""

    def __init__(self, name: str, total: int, reused: int, enabled: bool) -> None:
        self.name, self.total, self.reused = name, total, reused
        self.done = self.failed = 0
        self.t0 = time.perf_counter()
        self.bar: Any = None
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.thread: threading.Thread | None = None
        if not enabled or total - reused < 1:
            return
        stream = sys.stderr
        if stream is not None and stream.isatty():
            if total - reused < 2:
                return
            try:
                from tqdm import tqdm
            except ImportError:
                return
            self.bar = tqdm(total=total, initial=reused, desc=name, unit="run",
                            dynamic_ncols=True, file=stream)
            return
        self.thread = threading.Thread(target=self._tick, daemon=True,
                                       name="qpguide-progress")
        self.thread.start()

    def _tick(self) -> None:
        while not self.stop.wait(PROGRESS_INTERVAL):
            self._line()

    def _line(self, final: bool = False) -> None:
        with self.lock:
            elapsed = time.perf_counter() - self.t0
            done = self.reused + self.done
            head = (f"{self.name}: {done}/{self.total} runs done ({self.failed} failed, "
                    f"{self.reused} reused)")
            if final:
                text = f"{head} in {_duration(elapsed)}"
            elif self.done == 0:
                text = f"{head}, {_duration(elapsed)} elapsed, time left not known yet"
            else:
                left = elapsed / self.done * (self.total - done)
                text = f"{head}, {_duration(elapsed)} elapsed, about {_duration(left)} left"
        try:
            print(text, file=sys.stderr, flush=True)
        except (OSError, ValueError):  # stderr closed: progress is not worth failing for
            pass

    def update(self, failed: bool) -> None:
        with self.lock:
            self.done += 1
            self.failed += int(failed)
        if self.bar is not None:
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        if self.thread is not None:
            self.stop.set()
            self.thread.join()
            self._line(final=True)
