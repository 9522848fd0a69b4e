"""Tuning: the paper's "trial runs, like the gains of a PD controller" as an optimisation.

Each trial is one setting of the study's parameters, run on every path of the study. Its
metrics are aggregated over the paths into the objectives, and each constraint becomes
an Optuna constraint (``trial.set_constraint``): a hard requirement, never traded away.
Trials are asked for, run and told in batches; a setting already run (the same resolved
config, the same ``run_id``) is never run again, since the tracker is deterministic.

The Optuna study lives in a storage (by default a journal file in the output folder), so
running the command again resumes it, and several worker processes can share it.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from curvtrack._signals import InterruptHeld
from curvtrack.config import ConfigError, config_from_dict
from curvtrack.sweep.designs import Categorical, Parameter, Range, StudyError
from curvtrack.sweep.store import ResultsStore
from curvtrack.sweep.study import Study, run_id_of
from curvtrack.sweep.worker import children_ignore_sigint, run_batch
from curvtrack.tune.samplers import make_sampler, rehearse
from curvtrack.tune.spec import MAX_SAMPLER_SEED, Aggregate, TuneSpec, parse_tune

if TYPE_CHECKING:
    import optuna
    import pandas as pd

    from curvtrack.results import TrackSummary

__all__ = ["TrialRecord", "TuneOutcome", "Tuner", "distributions_of", "open_storage"]

JOURNAL_FILE = "optuna.journal"


def distributions_of(parameters: Sequence[Parameter]) -> dict[str, Any]:
    """Optuna distributions for the study's parameters (the sweep syntax)."""
    import optuna.distributions as od

    dists: dict[str, Any] = {}
    for p in parameters:
        if isinstance(p, Categorical):
            dists[p.name] = od.CategoricalDistribution(list(p.values))
        elif isinstance(p, Range):
            if p.step is not None and p.step > p.high - p.low and p.high > p.low:
                # Optuna would shrink the range to its low end, with a warning: one value.
                raise StudyError(
                    f"parameters.{p.name}: `step <= high - low` must hold to tune a range, "
                    f"but got (low={p.low}, high={p.high}, step={p.step})"
                )
            if p.num is not None:
                # A grid range: its points are the choices.
                dists[p.name] = od.CategoricalDistribution(p.grid())
            elif p.integer:
                dists[p.name] = od.IntDistribution(
                    int(p.low), int(p.high), log=p.log, step=int(p.step or 1)
                )
            else:
                dists[p.name] = od.FloatDistribution(p.low, p.high, log=p.log, step=p.step)
    return dists


def open_storage(storage: str | None, out: Path) -> Any:
    """The Optuna storage: a journal file (default: in ``out``) or an RDB URL as given."""
    if storage is not None and "://" in storage:
        return storage  # e.g. postgresql://user@host/db, passed straight to Optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    path = Path(storage) if storage is not None else out / JOURNAL_FILE
    if storage is not None and (not storage.strip() or path.is_dir()):
        what = "a folder" if storage.strip() else "no name"
        raise StudyError(
            f"--storage: must be a journal file or a database URL, but got {storage!r} ({what})"
        )
    for part in path.parents:
        if part.exists() and not part.is_dir():
            raise StudyError(
                f"--storage: {str(path)!r} is inside {str(part)!r}, a file; name a journal file "
                "in a folder"
            )
    path.parent.mkdir(parents=True, exist_ok=True)
    _check_journal(path)
    _check_stale_lock(path)
    return JournalStorage(JournalFileBackend(str(path)))


#: Seconds after which the journal's lock is taken for one left by a killed process: a
#: process holds it for the milliseconds of a write.
_STALE_LOCK_S = 5.0


def _check_stale_lock(path: Path) -> None:
    """Optuna locks a journal with a symbolic link beside it for each write; a process
    killed while writing leaves the link. Optuna waited for it (forever, in its earlier
    versions; now half a minute, warning in three lines every 10 s, before it removes
    it). A lock is waited for here until it is gone, as another process's is within
    milliseconds, or :data:`_STALE_LOCK_S` old: then it is a killed process's."""
    lock = path.with_name(path.name + ".lock")
    while True:
        try:
            age = time.time() - lock.lstat().st_mtime
        except FileNotFoundError:
            return
        if age > _STALE_LOCK_S:
            raise StudyError(
                f"--storage: {str(lock)!r} is a lock of the journal left by a process "
                f"stopped while writing ({age:.0f} s old; a write holds it for milliseconds); "
                "when no process is tuning with the journal, delete the lock"
            )
        time.sleep(0.01)


def _check_journal(path: Path) -> None:
    """A file that is not an Optuna journal is an error, before Optuna writes a record onto
    its end; and so is a journal whose last record was cut off (its process stopped while
    writing it): Optuna reads the records before it, but writes the next one onto its end,
    and the journal is then unreadable for good."""
    try:
        with path.open("rb") as handle:
            first = handle.readline(_FIRST_RECORD_MAX)
            size = handle.seek(0, os.SEEK_END)
            if size == 0:
                return
            handle.seek(size - 1)
            ends_whole = handle.read(1) == b"\n"
    except FileNotFoundError:
        return
    if first.endswith(b"\n"):
        try:
            record = json.loads(first)
        except ValueError:
            record = None
        is_record = isinstance(record, dict) and "op_code" in record
    else:  # the one record, cut off, or a line longer than read: how Optuna's records start
        is_record = first.startswith(b'{"op_code"')
    if not is_record:
        raise StudyError(
            f"--storage: {str(path)!r} is not an Optuna journal (its first line is no journal "
            "record); name a journal, or a file that does not exist yet"
        )
    if not ends_whole:
        raise StudyError(
            f"--storage: the last record of {str(path)!r} is cut off (a process stopped while "
            "writing it); when no process is tuning with it, delete what follows its last "
            "line break, and the trials before it are kept"
        )


#: Bytes of a journal's first line read to check it is a record (its first is a study's
#: creation, a few hundred bytes).
_FIRST_RECORD_MAX = 1 << 16


@dataclass(frozen=True, kw_only=True)
class TrialRecord:
    """One setting's aggregated result."""

    values: tuple[float, ...]
    violations: tuple[float, ...]
    metrics: dict[str, float]
    rows: list[dict[str, Any]]
    failed: str = ""

    @property
    def feasible(self) -> bool:
        return not self.failed and all(v <= 0.0 for v in self.violations)


class Tuner:
    """Runs the trials of one tuned study (in this process; see :func:`run_workers`)."""

    def __init__(
        self, study: Study, *, out: Path, storage: str | None = None, rehearse: bool = True
    ) -> None:
        """``rehearse``: try the sampler's options first (:meth:`rehearse_sampler`); a
        worker of :func:`run_workers` need not, its parent did."""
        if study.tune is None:
            raise StudyError(f"{study.name}: the study has no `tune` section")
        self.study = study
        self.spec: TuneSpec = parse_tune(study.tune)
        self.out = out
        self.storage_arg = storage
        self.dists = distributions_of(study.parameters)
        if not self.dists:
            raise StudyError("parameters: tuning needs at least one parameter to vary")
        self._check_reach()
        if rehearse:
            self.rehearse_sampler()
        self.store = ResultsStore(out / "trial_store")
        self._cache: dict[str, dict[str, Any]] = {}
        stored = self.store.load()
        if not stored.empty:
            for row in stored.to_dict("records"):
                self._cache.setdefault(str(row["run_id"]), _metrics_only(_str_keys(row)))

    def _check_reach(self) -> None:
        """A path the arm cannot reach is a one-line error before any trial, when no trial
        can change that (the study varies tracker values only): else every trial would
        fail, and tuning would end with no feasible setting and no word of why."""
        from curvtrack.config import check_reach

        if not all(name.startswith("tracker.") for name in self.study.parameter_names):
            return
        for path_name, path in self.study.paths:
            try:
                check_reach(config_from_dict(self.study.config_for({}, path)))
            except ConfigError as exc:
                raise StudyError(f"paths.{path_name}: {exc}") from None

    @functools.cached_property
    def base_summaries(self) -> list[tuple[str, TrackSummary | None, str]]:
        """The base config's own settings (the paper's, for the shipped configs) on each
        path: the summary, or None and why it failed. Computed once, for the printed
        comparison and the figures alike."""
        from curvtrack.config import run_track

        out: list[tuple[str, TrackSummary | None, str]] = []
        for path_name, path in self.study.paths:
            raw = self.study.config_for({}, path)
            try:
                out.append((path_name, run_track(config_from_dict(raw)).summary, ""))
            except (ConfigError, ValueError, ArithmeticError) as exc:
                out.append((path_name, None, str(exc)))
        return out

    # -- evaluation --------------------------------------------------------------------------
    def configs(
        self, point: Mapping[str, Any]
    ) -> list[tuple[str, str, dict[str, Any] | None, str]]:
        """(path, run_id, resolved config or None, error) for a setting on every path."""
        out: list[tuple[str, str, dict[str, Any] | None, str]] = []
        for path_name, path in self.study.paths:
            raw = self.study.config_for(point, path)
            try:
                resolved = config_from_dict(raw, origin=self.study.name).resolved()
            except ConfigError as exc:
                out.append((path_name, run_id_of(raw), None, str(exc)))
                continue
            out.append((path_name, run_id_of(resolved), resolved, ""))
        return out

    def evaluate(self, points: Sequence[Mapping[str, Any]]) -> list[TrialRecord]:
        """Run the settings on every path (skipping runs already done) and aggregate."""
        planned = [self.configs(p) for p in points]
        todo: dict[str, dict[str, Any]] = {}
        for runs in planned:
            for _, run_id, config, _ in runs:
                if config is not None and run_id not in self._cache:
                    todo[run_id] = config
        if todo:
            rows = run_batch(list(todo.items()))
            for row in rows:
                self._cache[row["run_id"]] = _metrics_only(row)
        return [self._record(point, runs) for point, runs in zip(points, planned, strict=True)]

    def _record(
        self, point: Mapping[str, Any], runs: list[tuple[str, str, dict[str, Any] | None, str]]
    ) -> TrialRecord:
        rows = []
        errors = []
        for path_name, run_id, config, error in runs:
            if config is None:
                row = {"run_id": run_id, "status": "failed", "error": error}
            else:
                row = dict(self._cache[run_id])
            row = {"path": path_name, **point, **row}
            rows.append(row)
            if row["status"] != "ok":
                errors.append(f"{path_name}: {row['error']}")
        spec = self.spec
        if errors:
            nan = math.nan
            return TrialRecord(
                values=tuple(nan for _ in spec.objectives),
                violations=tuple(math.inf for _ in spec.constraints),
                metrics={},
                rows=rows,
                failed="; ".join(errors),
            )

        def agg(metric: str, sign: float) -> float:
            return spec.aggregate([float(r[metric]) for r in rows], sign)

        values = tuple(agg(o.metric, o.sign) for o in spec.objectives)
        # A constraint must hold on every path, whatever the aggregate of the objectives:
        # its value is the worst path's.
        worst = Aggregate(kind="worst")
        violations = tuple(
            c.violation(worst([float(r[c.metric]) for r in rows], c.sign)) for c in spec.constraints
        )
        metrics = {o.metric: v for o, v in zip(spec.objectives, values, strict=True)}
        for c in spec.constraints:
            metrics.setdefault(c.metric, worst([float(r[c.metric]) for r in rows], c.sign))
        return TrialRecord(values=values, violations=violations, metrics=metrics, rows=rows)

    # -- the Optuna loop ----------------------------------------------------------------------
    @property
    def directions(self) -> list[Literal["minimize", "maximize"]]:
        return [
            "minimize" if o.direction == "minimize" else "maximize" for o in self.spec.objectives
        ]

    def rehearse_sampler(self) -> None:
        """The sampler's options tried on a study in memory (see :func:`.samplers.rehearse`)."""
        rehearse(self.spec.sampler, self.dists, self.directions, len(self.spec.constraints))

    def optuna_study(self, seed_offset: int = 0) -> optuna.Study:
        import optuna
        from sqlalchemy.exc import SQLAlchemyError  # Optuna's RDB storage raises these

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        sampler_spec = self.spec.sampler
        if sampler_spec.seed is not None and seed_offset:
            from dataclasses import replace

            # Within Optuna's 32-bit seeds, whatever the study's seed.
            seed = (sampler_spec.seed + seed_offset) % (MAX_SAMPLER_SEED + 1)
            sampler_spec = replace(sampler_spec, seed=seed)
        sampler = make_sampler(sampler_spec)
        try:
            study = optuna.create_study(
                storage=open_storage(self.storage_arg, self.out),
                sampler=sampler,
                study_name=self.study.name,
                directions=self.directions,
                load_if_exists=True,
            )
        except StudyError:
            raise  # the storage's own check, said already
        except (
            ImportError,
            ValueError,
            SQLAlchemyError,
            AssertionError,
            KeyError,
            TypeError,
        ) as exc:
            # A URL of an unknown database, an unreachable one, a file that is no journal,
            # a journal's record that Optuna cannot replay (an unknown operation, a record
            # that is no mapping or lacks a key: Optuna asserts, or indexes it as it is).
            where = self.storage_arg or str(self.out / JOURNAL_FILE)
            message = " ".join(str(exc).split("\n")[0].split())
            if not isinstance(exc, (ImportError, ValueError, SQLAlchemyError)):
                message = f"a record it cannot replay ({type(exc).__name__}: {message})"
            raise StudyError(
                f"--storage: cannot open {where!r} as an Optuna storage: {message}"
            ) from None
        stored = [d.name.lower() for d in study.directions]
        directions = self.directions
        if stored != directions:
            raise StudyError(
                f"tune.objectives: the stored study {self.study.name!r} has directions "
                f"{stored}, but the study file asks for {directions}; use another --out or "
                "--storage"
            )
        # The stored values must mean what this study file's do: Optuna keeps only their
        # directions, and a metric or paths changed on resume would be compared as alike.
        meaning = self._values_meaning()
        stored_meaning = study.user_attrs.get(_VALUES_MEANING)
        if stored_meaning is None:
            study.set_user_attr(_VALUES_MEANING, meaning)
        elif stored_meaning != meaning:
            raise StudyError(
                f"tune.objectives: the stored study {self.study.name!r} holds values of "
                f"{stored_meaning}, but the study file asks for {meaning}; use another --out "
                "or --storage"
            )
        self._check_stored_distributions(study)
        return study

    def _values_meaning(self) -> str:
        """What a trial's values are, in words: the objectives' metrics, aggregated how,
        over which paths."""
        agg = self.spec.aggregate
        how = f"quantile {agg.q:g}" if agg.kind == "quantile" else agg.kind
        metrics = ", ".join(o.metric for o in self.spec.objectives)
        paths = ", ".join(name for name, _ in self.study.paths)
        return f"{metrics} ({how} over the paths {paths})"

    def _check_stored_distributions(self, study: optuna.Study) -> None:
        """A parameter whose kind changed since the stored trials (a range become a list,
        a list's values changed, a range become log-scaled) is a one-line error before any
        trial starts: Optuna would refuse it only inside ``ask``, with a trial left running."""
        from optuna.distributions import check_distribution_compatibility

        unchecked = dict(self.dists)
        for trial in study.get_trials(deepcopy=False):
            for name, stored in trial.distributions.items():
                if name not in unchecked:
                    continue
                given = unchecked.pop(name)
                try:
                    check_distribution_compatibility(stored, given)
                except ValueError as exc:
                    raise StudyError(
                        f"parameters.{name}: the stored study {self.study.name!r} has it as "
                        f"{stored}, but the study file gives {given} ({exc}); use another "
                        "--out or --storage"
                    ) from None
            if not unchecked:
                return

    def run(
        self,
        trials: int,
        *,
        seed_offset: int = 0,
        progress: bool = False,
        stop: Callable[[], bool] | None = None,
    ) -> int:
        """Ask, run and tell ``trials`` more trials in batches; return how many were told.
        ``stop``: asked before each batch; true ends the run early (see :func:`run_workers`)."""
        import optuna
        from optuna.trial import TrialState
        from tqdm import tqdm

        study = self.optuna_study(seed_offset)
        told = 0
        bar = tqdm(total=trials, disable=not progress, unit="trial", desc=self.study.name)
        try:
            while told < trials and not (stop is not None and stop()):
                size = min(self.spec.batch, trials - told)
                # Ctrl-C is held while trials are asked for and told: one that came
                # between the two would leave the trials asked running in the storage.
                asked: list[optuna.trial.Trial] = []
                with InterruptHeld() as held, warnings.catch_warnings():
                    warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                    while len(asked) < size and not held.pending:
                        asked.append(study.ask(fixed_distributions=self.dists))
                    if held.pending:
                        _tell_interrupted(study, asked)
                if held.pending:
                    raise KeyboardInterrupt
                try:
                    records = self.evaluate([t.params for t in asked])
                except KeyboardInterrupt:
                    with InterruptHeld():
                        _tell_interrupted(study, asked)
                    raise
                with InterruptHeld() as held:
                    # The rows first: a kill between the two leaves rows of trials not told
                    # (left out of the tables), not a told trial without its rows.
                    pairs = zip(asked, records, strict=True)
                    self.store.append(
                        [{"trial": t.number, **r} for t, rec in pairs for r in rec.rows]
                    )
                    for trial, record in zip(asked, records, strict=True):
                        for c, v in zip(self.spec.constraints, record.violations, strict=True):
                            trial.set_constraint(c.text, v)
                        for key, value in record.metrics.items():
                            trial.set_user_attr(key, value)
                        if record.failed:
                            trial.set_user_attr("error", record.failed)
                            study.tell(trial, state=TrialState.FAIL)
                        else:
                            study.tell(trial, list(record.values))
                told += size
                bar.update(size)
                if held.pending:
                    raise KeyboardInterrupt
        finally:
            bar.close()
        return told


def _tell_interrupted(study: optuna.Study, asked: Sequence[optuna.trial.Trial]) -> None:
    """Tell the trials of an interrupted batch as failed: none is left running."""
    from optuna.trial import TrialState

    for trial in asked:
        trial.set_user_attr("error", "interrupted")
        study.tell(trial, state=TrialState.FAIL)


def _str_keys(row: Mapping[Any, Any]) -> dict[str, Any]:
    return {str(k): v for k, v in row.items()}


@functools.cache
def run_columns() -> tuple[str, ...]:
    """The columns of a run in ``trials.csv``, after the trial's own (number, path,
    parameters): a sweep's results table's, in its order."""
    from curvtrack.sweep.study import RUN_COLUMNS

    lengths = ("path_length", "reachable_length", "traversed_length")
    return ("run_id", *RUN_COLUMNS, *lengths)


def _metrics_only(row: Mapping[str, Any]) -> dict[str, Any]:
    """A stored run row without the columns that belong to a trial (number, parameters),
    in the order of :func:`run_columns`: the engines' rows order their keys differently."""
    return {k: row[k] for k in run_columns() if k in row}


#: The Optuna study's user attribute that says what its trials' values are.
_VALUES_MEANING = "curvtrack:values"


#: In a worker process of :func:`run_workers`: the parent's request to stop after the
#: batch in hand (set by :func:`_start_worker`).
_WORKER_STOP: Any = None


def _start_worker(stop: Any, abort: Any, parent: int) -> None:
    """A worker leaves Ctrl-C to its parent, which asks it to stop through ``stop``: it
    ends after telling the trials of its batch, so none is left running in the storage and
    no worker prints a traceback of its own. SIGTERM (a scheduler's, sent to every process
    of the job) asks the same of every worker: ended by it at once, a worker left its
    trials running, maybe the journal's lock, and the parent waited for it half a minute.
    A SIGTERM once ``abort`` is set is the parent ending the pool (its grace is over, or
    Ctrl-C came twice): the worker ends at once, where it hung the parent's exit. It exits
    when the parent is gone (killed, it cannot ask): else it would tune on alone."""
    import signal

    from curvtrack.sweep.worker import watch_parent

    def terminate(signum: int, frame: Any) -> None:
        if abort.is_set():
            # Ended as by default: an exception here, in its exit's own code, printed a
            # traceback.
            signal.signal(signum, signal.SIG_DFL)
            signal.raise_signal(signum)
        stop.set()

    global _WORKER_STOP
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, terminate)
    # A worker shows no progress bar, but tqdm makes its lock a multiprocessing one, which
    # a worker ended by the pool leaves for the resource tracker to report as leaked.
    import threading

    from tqdm import tqdm

    tqdm.set_lock(threading.RLock())
    watch_parent(parent)
    _WORKER_STOP = stop


def _worker(study: Study, out: Path, storage: str | None, trials: int, seed_offset: int) -> int:
    stop = _WORKER_STOP.is_set if _WORKER_STOP is not None else None
    tuner = Tuner(study, out=out, storage=storage, rehearse=False)
    return tuner.run(trials, seed_offset=seed_offset, stop=stop)


def run_workers(tuner: Tuner, *, trials: int, workers: int, progress: bool) -> int:
    """Run ``trials`` trials: with ``tuner`` here when ``workers`` is 1, else in that many
    processes that share its storage. Each worker's sampler is seeded apart, so they do not
    propose alike."""
    # A worker with no trial to run would only start an interpreter.
    workers = min(workers, trials)
    if workers == 1:
        return tuner.run(trials, progress=progress)
    shares = [trials // workers + (1 if k < trials % workers else 0) for k in range(workers)]
    tuner.optuna_study()  # create it once, before the race
    study, out, storage = tuner.study, tuner.out, tuner.storage_arg
    ctx = get_context("spawn")
    stop, abort = ctx.Event(), ctx.Event()
    with children_ignore_sigint():
        pool = ctx.Pool(workers, initializer=_start_worker, initargs=(stop, abort, os.getpid()))
    with pool, _aborting(abort):
        results = [
            pool.apply_async(_worker, (study, out, storage, share, k))
            for k, share in enumerate(shares)
            if share
        ]
        try:
            told = sum(r.get() for r in results)
            # The workers end on their own: leaving the pool stops them at once, and the
            # semaphores they were given are then reported leaked at exit.
            pool.close()
            pool.join()
            return told
        except KeyboardInterrupt:
            # The workers finish the batch in hand and tell it: leaving the pool at once
            # would stop them with those trials left running in the storage, maybe in the
            # middle of a journal's record (cut off, it makes the journal unreadable).
            # Ctrl-C again (or SIGTERM) meanwhile is held, until the pool is ended: one in
            # the pool's join left it half ended, and its end then waited for good.
            with InterruptHeld():
                stop.set()
                pool.close()
                deadline = time.monotonic() + _WORKER_GRACE_S
                for r in results:
                    r.wait(max(0.0, deadline - time.monotonic()))
                if all(r.ready() for r in results):
                    # The workers end on their own, and the pool's queues and locks are
                    # released in order (stopped at once, they are reported leaked).
                    pool.join()
                else:  # past the grace: the pool ends them
                    abort.set()
                    pool.terminate()
            raise


@contextlib.contextmanager
def _aborting(abort: Any) -> Iterator[None]:
    """Set ``abort`` on leaving the block: the pool then ends its workers (its SIGTERM
    ends a worker only then; before, it is a scheduler's, and asks it to stop)."""
    try:
        yield
    finally:
        abort.set()


#: Seconds the workers of an interrupted tuning get to tell the batch in hand.
_WORKER_GRACE_S = 30.0


@dataclass(frozen=True, kw_only=True)
class TuneOutcome:
    """Everything a tuning run produced."""

    study: Study
    spec: TuneSpec
    trials: pd.DataFrame  # one row per trial and path
    per_trial: pd.DataFrame  # one row per trial: parameters, aggregated metrics, feasibility
    chosen: int | None  # the chosen trial's number; None when no setting is feasible
    pareto: pd.DataFrame | None
    out: Path
    told: int
    tuner: Tuner
