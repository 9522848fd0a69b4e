"""The ``curvtrack`` command: ``track`` one config, ``reproduce`` the paper's Section 4,
``sweep`` a parameter study, ``compare`` runs, ``bench`` the engines, ``tune`` a study's
settings with Optuna and ``autotune`` a new path.

Importing this module is cheap: pandas, matplotlib and the config layer are imported by
the commands that use them, so ``curvtrack --help`` starts fast.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from curvtrack import __version__

if TYPE_CHECKING:
    from curvtrack.results import TrackSummary

__all__ = ["build_parser", "console", "main"]

PROG = "curvtrack"
#: Exit codes: bad input or a failed write, an interrupt (128 + SIGINT) and a request to
#: terminate (128 + SIGTERM).
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143


class _TerminateAsInterrupt:
    """SIGTERM (``kill``, a batch scheduler at the end of a job's time) taken as Ctrl-C
    for the block: the command stores what is finished and stops as it does on Ctrl-C,
    where SIGTERM's default ends the process at once, the table and manifest unwritten.
    It calls the handler that takes Ctrl-C at that moment (a tuning holds it until its
    batch is told), or raises KeyboardInterrupt where Ctrl-C is ignored; ``received``
    tells the two apart. Only in the main thread, where Python takes signals."""

    def __init__(self) -> None:
        self.received = False
        self._installed = False
        self._previous: Any = None

    def _take(self, signum: int, frame: Any) -> None:
        self.received = True
        handler = signal.getsignal(signal.SIGINT)
        if callable(handler):
            handler(signal.SIGINT, frame)  # Python's raises KeyboardInterrupt; a hold notes it
        else:
            # Ctrl-C ignored, as a script's background job has it: SIGTERM still stops the
            # command (raised as Ctrl-C, it was ignored too, and the sweep ran to its end).
            raise KeyboardInterrupt

    def __enter__(self) -> _TerminateAsInterrupt:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGTERM, self._take)
            self._installed = True
        return self

    def __exit__(self, *exc: object) -> None:
        if self._installed:
            self._installed = False
            # None (set outside Python, not to be put back) leaves SIGTERM's default.
            previous = signal.SIG_DFL if self._previous is None else self._previous
            signal.signal(signal.SIGTERM, previous)


class _ArgumentParser(argparse.ArgumentParser):
    """Usage errors in this program's one-line ``curvtrack: error: ...`` form, with the
    command whose ``--help`` tells more."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{PROG}: error: {message} (see `{self.prog} --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _ArgumentParser(
        prog=PROG,
        description="Curvature-theory path tracking for planar two-DOF robots "
        "(Ambike & Schmiedeler, 2008).",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    # Not required here: ``main`` says which is missing, a command or an option unknown.
    commands = parser.add_subparsers(
        dest="command", metavar="COMMAND", parser_class=_ArgumentParser
    )

    track = commands.add_parser(
        "track",
        help="track the path of one config and write its tables and figures",
        description="Track the path of one config; print the summary and write steps.csv, "
        "summary.json, config.yaml (the resolved config) and the figures in DIR.",
    )
    track.add_argument("config", metavar="CONFIG.yaml", help="the run's config file")
    track.add_argument(
        "--set",
        dest="overrides",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        help="override a config value by its dotted key, e.g. "
        "tracker.position_error_limit=3 (repeatable)",
    )
    _add_out_and_plot(track, "runs/<config name>", "fig_path.png and fig_joints_error.png")
    track.set_defaults(handler=_cmd_track)

    reproduce = commands.add_parser(
        "reproduce",
        help="run the paper's three examples and compare with its reported figures",
        description="Run the bundled configs paper_table1, paper_curvature_0009 and "
        "paper_position_3mm; write reproduction.csv, reproduction.md and a folder per "
        "config in DIR, and print the table.",
    )
    reproduce.add_argument(
        "--out",
        metavar="DIR",
        type=_out_folder,
        default=Path("results", "paper"),
        help="output folder (default: results/paper)",
    )
    reproduce.set_defaults(handler=_cmd_reproduce)

    sweep = commands.add_parser(
        "sweep",
        help="run a parameter study: every setting of a study file on every path",
        description="Run every setting of STUDY.yaml on every path, in parallel and "
        "resumably; write results.parquet, results.csv, manifest.json and the comparison "
        "figures in DIR, and print a summary.",
    )
    sweep.add_argument("study", metavar="STUDY.yaml", help="the study file")
    sweep.add_argument(
        "--workers",
        metavar="N",
        type=_workers,
        default=None,
        help="threads for the runs that vary tracker values only, worker processes for the "
        "others (default: all cores; 1 runs serially)",
    )
    sweep.add_argument(
        "--fresh", action="store_true", help="discard stored results and run everything again"
    )
    _add_out_and_plot(sweep, "runs/<study name>", "the comparison figures")
    sweep.set_defaults(handler=_cmd_sweep)

    compare = commands.add_parser(
        "compare",
        help="overlay two or more runs in a Fig. 7-style figure",
        description="Redo two or more runs and overlay their joint angles, position errors "
        "and generated paths. A run is a track config, a `curvtrack track` output folder, "
        "or STUDY_DIR@RUN_ID (a unique prefix of the id is enough).",
    )
    compare.add_argument("runs", metavar="CONFIG_OR_RUN", nargs="+", help="the runs to compare")
    compare.add_argument(
        "--out",
        metavar="FILE",
        type=_out_figure,
        default=Path("compare.png"),
        help="the figure file (default: compare.png)",
    )
    compare.set_defaults(handler=_cmd_compare)

    bench = commands.add_parser(
        "bench",
        help="measure the speed of one run, of sweeps and of a shell loop of track",
        description="Time one run of the paper's example with each engine, sweeps on all "
        "cores, a shell loop of `curvtrack track`, and how the cost grows with the number "
        "of runs and the path length; print the figures and write them as JSON.",
    )
    bench.add_argument(
        "--quick", action="store_true", help="smaller samples (seconds, not minutes)"
    )
    bench.add_argument("--out", metavar="FILE", type=_out_file, help="write the figures as JSON")
    bench.set_defaults(handler=_cmd_bench)

    tune = commands.add_parser(
        "tune",
        help="tune the settings of a study's `tune` section with Optuna",
        description="Run or resume the Optuna study of STUDY.yaml's `tune` section; write "
        "trials.parquet, trials.csv, best.yaml, pareto.csv and the figures in DIR, and print "
        "the chosen setting against the base settings.",
    )
    tune.add_argument("study", metavar="STUDY.yaml", help="a study file with a `tune` section")
    _add_tune_options(tune, "runs/<study name>")
    tune.set_defaults(handler=_cmd_tune)

    autotune = commands.add_parser(
        "autotune",
        help="auto-tune every Table 1 parameter for a new path",
        description="Search every Table 1 parameter over the default ranges for the fewest "
        "steps, subject to the max position error and full coverage. CONFIG is a track "
        "config, or a path config for the paper's arm.",
    )
    autotune.add_argument("config", metavar="PATH_OR_TRACK_CONFIG", help="the path to tune for")
    autotune.add_argument(
        "--max-error",
        metavar="MM",
        type=_positive_float,
        required=True,
        help="the largest permissible max position error (mm)",
    )
    autotune.add_argument("--seed", type=int, default=0, help="the sampler's seed (default: 0)")
    _add_tune_options(autotune, "runs/autotune_<config name>", default_trials=200)
    autotune.set_defaults(handler=_cmd_autotune)
    return parser


def _add_tune_options(
    parser: argparse.ArgumentParser, default_out: str, default_trials: int | None = None
) -> None:
    parser.add_argument(
        "--trials",
        metavar="N",
        type=_positive_int,
        default=default_trials,
        help="trials to add (default: "
        + (str(default_trials) if default_trials else "the study's tune.trials")
        + ")",
    )
    parser.add_argument(
        "--workers", metavar="N", type=_workers, default=1, help="processes (default: 1)"
    )
    parser.add_argument(
        "--storage",
        metavar="URL",
        help="Optuna storage: a journal file (default: DIR/optuna.journal) or an RDB URL such "
        "as postgresql://user@host/db, shared by workers on several machines",
    )
    _add_out_and_plot(parser, default_out, "the tuning figures")


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, but got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, but got {text!r}")
    return value


def _add_out_and_plot(parser: argparse.ArgumentParser, default_out: str, figures: str) -> None:
    parser.add_argument(
        "--out", metavar="DIR", type=_out_folder, help=f"output folder (default: {default_out})"
    )
    parser.add_argument(
        "--plot",
        action=argparse.BooleanOptionalAction,
        default=True,
        help=f"write {figures} (default: yes)",
    )


def _workers(text: str) -> int:
    from curvtrack._cpus import limit_reason, max_workers

    value, limit = _positive_int(text), max_workers()
    if value > limit:
        raise argparse.ArgumentTypeError(
            f"must be at most {limit} ({limit_reason()}), but got {value}"
        )
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, but got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, but got {value}")
    return value


def _summary_lines(summary: TrackSummary) -> list[tuple[str, str]]:
    s = summary
    return [
        ("steps", f"{s.steps}"),
        (
            "corrections",
            f"{s.corrections} ({s.corrections_lambda} with lambda, {s.corrections_mu} with mu "
            "driving)",
        ),
        ("switches", f"{s.switches}"),
        (
            "max position error",
            f"{s.max_position_error:.3f} mm (overshoot {s.overshoot_pct:.1f} %)",
        ),
        ("rms position error", f"{s.rms_position_error:.3f} mm"),
        ("max tangential error", f"{s.max_tangential_error_deg:.2f} deg"),
        (
            "coverage",
            f"{100.0 * s.coverage:.2f} % of {s.reachable_length:.1f} mm reachable "
            f"({s.path_length:.1f} mm path)",
        ),
        ("termination", s.termination),
    ]


def format_pairs(pairs: Sequence[tuple[str, str]]) -> str:
    """Key/value lines with the values aligned."""
    width = max(len(key) for key, _ in pairs)
    return "\n".join(f"{key:<{width}}  {value}" for key, value in pairs)


def _cmd_track(args: argparse.Namespace) -> int:
    from curvtrack.config import ConfigError, load_track_config, run_track
    from curvtrack.reproduce import CONFIG_FILE, write_run

    config = load_track_config(args.config, args.overrides)
    out: Path = args.out if args.out is not None else Path("runs", config.name)
    written = out / CONFIG_FILE
    if written.exists() and written.samefile(args.config):
        # The user's own file, its comments and all, was replaced with the resolved config.
        option = "--out" if args.out is not None else "--out (default runs/<name>)"
        raise ConfigError(
            option,
            f"{str(out)!r} holds the config file {str(args.config)!r} itself, which the run "
            f"would replace with its resolved config; name another folder",
        )
    result = run_track(config)
    write_run(result, out, config=config.resolved(), plot=args.plot)
    pairs = [("config", config.name), *_summary_lines(result.summary), ("output", str(out))]
    print(format_pairs(pairs))
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from curvtrack.reproduce import reproduce, reproduction_markdown

    table = reproduce(args.out)
    print(reproduction_markdown(table), end="")
    print(f"\nwritten to {args.out}")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from curvtrack.sweep.engine import run_study
    from curvtrack.sweep.report import RunRef, best_rows, summary_text, write_overlay
    from curvtrack.sweep.study import load_study

    study = load_study(args.study)
    _load_fast_engine()
    outcome = run_study(study, workers=args.workers, out=args.out, fresh=args.fresh)
    table = outcome.table
    print(
        summary_text(
            table,
            study,
            computed=outcome.computed,
            skipped=outcome.skipped,
            repeated=outcome.repeated,
        )
    )
    if args.plot:
        from curvtrack.sweep.plots import write_sweep_figures

        written = write_sweep_figures(table, study.parameter_names, outcome.out)
        notes: tuple[str, ...] = ()
        best = best_rows(table, study.metric, study.direction, count=1)
        if not best.empty:
            import json

            row = best.iloc[0]
            config = json.loads(row["config"])
            base = study.config_for({}, dict(study.paths)[row["path"]])
            refs = [
                RunRef(label=f"best ({row['run_id'][:8]})", config=config),
                RunRef(label="base settings", config=base, optional=True),
            ]
            overlay = write_overlay(refs, outcome.out / "fig_overlay.png")
            written.append(overlay.path)
            notes = overlay.left_out
        print("figures: " + ", ".join(p.name for p in written))
        for note in notes:
            print(note)
    else:
        written = []
    # A folder swept again: the figures of the sweep before that this one does not make
    # (a heatmap of two parameters, all of them with --no-plot) would pass for its own.
    for name in SWEEP_FIGURES:
        if outcome.out / name not in written:
            (outcome.out / name).unlink(missing_ok=True)
    print(f"results: {outcome.out / 'results.parquet'}")
    return 0


def _load_fast_engine() -> None:
    """The compiled loop loaded before the runs start, with a word on stderr when that means
    compiling it (minutes, after an install): a sweep or tuning is otherwise silent then."""
    from curvtrack.fast import load_compiled

    def notice(message: str) -> None:
        print(f"{PROG}: {message}", file=sys.stderr, flush=True)

    # A failure here is met again by the runs, which report it (a failed run, or the
    # reference engine's result for a run the fast engine cannot take).
    with contextlib.suppress(Exception):
        load_compiled(notice)


#: Every figure ``curvtrack sweep`` may write in its output folder.
SWEEP_FIGURES = ("fig_main_effects.png", "fig_heatmap.png", "fig_pareto.png", "fig_overlay.png")


def _cmd_bench(args: argparse.Namespace) -> int:
    from curvtrack.bench import main_bench

    return main_bench(args.quick, args.out)


def _cmd_compare(args: argparse.Namespace) -> int:
    from curvtrack.sweep.report import check_figure_file, resolve_ref, write_overlay

    if len(args.runs) < 2:
        return _fail(f"compare needs two or more runs, but got {len(args.runs)}")
    check_figure_file(args.out, "--out")
    refs = [resolve_ref(text) for text in args.runs]
    out = write_overlay(refs, args.out).path
    print(f"compared {', '.join(r.label for r in refs)}: {out}")
    return 0


def _run_tune(study: object, args: argparse.Namespace) -> int:
    from curvtrack.sweep.study import Study
    from curvtrack.tune import tune
    from curvtrack.tune.report import summary_text

    assert isinstance(study, Study)
    _load_fast_engine()
    out = args.out if args.out is not None else Path("runs", study.name)
    outcome = tune(
        study,
        trials=args.trials,
        workers=args.workers,
        storage=args.storage,
        out=out,
        plot=args.plot,
        progress=sys.stderr.isatty(),
    )
    print(summary_text(outcome, outcome.tuner))
    print(f"outputs: {out}")
    return 0


def _cmd_tune(args: argparse.Namespace) -> int:
    from curvtrack.sweep.study import load_study

    return _run_tune(load_study(args.study), args)


def _cmd_autotune(args: argparse.Namespace) -> int:
    from curvtrack.tune.autotune import autotune_study

    study = autotune_study(
        args.config, max_error=args.max_error, trials=args.trials, seed=args.seed
    )
    return _run_tune(study, args)


def _one_line(exc: BaseException) -> str:
    text = " ".join(part.strip() for part in str(exc).splitlines() if part.strip())
    return text or type(exc).__name__


def _os_error_message(exc: OSError) -> str:
    if exc.strerror and exc.filename is not None:
        return f"{exc.strerror}: {exc.filename}"
    return exc.strerror or _one_line(exc)


def _silence_stdout() -> None:
    """Point stdout at devnull, so that flushing it at exit raises no second error."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # stdout without a file descriptor (captured)
        pass


def _exit_code(code: object) -> int:
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    print(code, file=sys.stderr)  # SystemExit with a message: exit status 1
    return 1


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``curvtrack`` command; return its exit status (never raises SystemExit)."""
    parser = build_parser()
    try:
        args, unknown = parser.parse_known_args(argv)
        # The command's own parser reports what it does not know (argparse would report it
        # at the top, after asking for a command that may well be there).
        command = _subparsers(parser).get(args.command or "", parser)
        if unknown:
            command.error(f"unrecognized arguments: {' '.join(unknown)}")
        if args.command is None:
            parser.error(f"a command is required: one of {', '.join(_subparsers(parser))}")
    except SystemExit as exc:  # --help, --version, usage errors
        return _exit_code(exc.code)
    termination = _TerminateAsInterrupt()
    try:
        # The input errors a command may raise, all reported in one line.
        from curvtrack.config import RUN_ERRORS
        from curvtrack.sweep.designs import StudyError, WorkerLost

        input_errors: tuple[type[Exception], ...] = (*RUN_ERRORS, StudyError)
        try:
            with warnings.catch_warnings(), termination:
                # A library's warning (scipy's, on a Sobol design of 1,000 samples, say) in
                # one line, as the errors are, not with a line of its source code.
                warnings.showwarning = _show_warning
                status: int = args.handler(args)
        except input_errors as exc:
            return _fail(_one_line(exc))
        except WorkerLost as exc:  # not the input's fault: exit status 1, in one line
            print(f"{PROG}: error: {exc}", file=sys.stderr)
            return 1
        except BrokenPipeError:  # stdout closed early (`curvtrack ... | head`): not an error
            _silence_stdout()
            return 1
        except OSError as exc:
            return _fail(_os_error_message(exc))
    except KeyboardInterrupt:
        if termination.received:
            print(f"{PROG}: terminated (SIGTERM)", file=sys.stderr)
            return EXIT_TERMINATED
        print(f"{PROG}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return status


def console() -> int:
    """The ``curvtrack`` command and ``python -m curvtrack``: :func:`main` on the command
    line's arguments. What is left after it is the interpreter's exit, which joins the
    sweep's threads and worker processes: Ctrl-C there printed a traceback from inside
    ``threading``. Everything is written by then, so Ctrl-C there ends the process as
    the signal does by default."""
    try:
        status = main()
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_DFL)
    except KeyboardInterrupt:
        # Ctrl-C again while :func:`main` reported the first (it said so once), or before
        # the default was back: a traceback from these lines.
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        return EXIT_INTERRUPTED
    return status


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: Any = None,
    line: str | None = None,
) -> None:
    print(f"{PROG}: warning: {' '.join(str(message).split())}", file=sys.stderr)


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """The parser of each command, by name."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _out_path(text: str) -> Path:
    """An output file or folder: an empty one would be the current folder, unasked."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    return Path(text)


def _out_file(text: str) -> Path:
    """An output file: as :func:`_out_figure`, and not a folder (``Is a directory`` named
    no option)."""
    path = _out_figure(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a folder; name a file")
    return path


def _out_figure(text: str) -> Path:
    """A figure file: not empty, and no folder above it a file (``File exists`` or ``Not
    a directory`` named no option); a folder is left to ``check_figure_file``, whose
    message names a file to give."""
    path = _out_path(text)
    _no_file_above(text, path, path.parents, "a file")
    return path


def _out_folder(text: str) -> Path:
    """An output folder: not empty, and neither it nor a folder above it a file (the
    error would otherwise name a file inside it, and not the option)."""
    path = _out_path(text)
    _no_file_above(text, path, (path, *path.parents), "a folder")
    return path


def _no_file_above(text: str, path: Path, parts: Sequence[Path], kind: str) -> None:
    """Refuse ``path`` (as given, ``text``) when one of ``parts``, itself or the folders
    above it, is a file or a dangling link: nothing can be made there."""
    for part in parts:
        if part.exists() and not part.is_dir():
            what = "is a file" if part == path else f"is inside {str(part)!r}, a file"
            raise argparse.ArgumentTypeError(f"{text!r} {what}; name {kind}")
        if part.is_symlink() and not part.exists():  # it said "File exists"
            link = f"a symbolic link to {os.readlink(part)!r}, which does not exist"
            what = f"is {link}" if part == path else f"is inside {str(part)!r}, {link}"
            raise argparse.ArgumentTypeError(f"{text!r} {what}; name {kind}")


def _fail(message: str) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
