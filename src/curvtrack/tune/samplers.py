"""Optuna samplers by name: each a sampler class and the defaults curvtrack gives it."""

from __future__ import annotations

import inspect
import warnings
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Literal

from curvtrack.sweep.designs import StudyError
from curvtrack.tune.spec import SamplerSpec

if TYPE_CHECKING:
    import optuna

__all__ = ["make_sampler", "rehearse"]

#: Each sampler type's class in ``optuna.samplers`` and the options curvtrack sets unless
#: the study does.
_SAMPLERS: dict[str, tuple[str, dict[str, Any]]] = {
    # multivariate TPE models the parameters jointly, which the tracker's limits need.
    "tpe": ("TPESampler", {"multivariate": True}),
    "nsga2": ("NSGAIISampler", {}),
    # The tracker is deterministic: no observation noise to model.
    "gp": ("GPSampler", {"deterministic_objective": True}),
    "cmaes": ("CmaEsSampler", {}),
    "random": ("RandomSampler", {}),
    "qmc": ("QMCSampler", {"scramble": True}),
}

#: The types an option annotated with these names takes (Optuna's annotations are strings).
_SIMPLE_TYPES: dict[str, tuple[type, ...]] = {
    "bool": (bool,),
    "int": (int,),
    "float": (int, float),
    "str": (str,),
    "None": (type(None),),
}


#: Options of a sampler that must be positive, which Optuna takes without a check: CMA-ES
#: from a ``sigma0`` of 0 or less proposed one setting over and over.
_POSITIVE: dict[str, tuple[str, ...]] = {"cmaes": ("sigma0",)}


def _check_options(cls: type, kind: str, options: dict[str, Any]) -> None:
    """Unknown options, and options of a plain type (numbers, flags, names) given a value of
    another, are one-line errors here: Optuna takes some of them without a check and fails
    only when it first uses them, inside a trial."""
    parameters = {k: p for k, p in inspect.signature(cls).parameters.items() if k != "seed"}
    for key, value in options.items():
        if key not in parameters:
            raise StudyError(
                f"tune.sampler: unknown option {key!r} for {kind}; "
                f"valid options: {', '.join(parameters)}"
            )
        annotation = parameters[key].annotation
        parts = [p.strip() for p in annotation.split("|")] if isinstance(annotation, str) else []
        if not parts or not all(p in _SIMPLE_TYPES for p in parts):
            continue  # a callable, another sampler and the like: the constructor checks it
        allowed = tuple(t for p in parts for t in _SIMPLE_TYPES[p])
        if not isinstance(value, allowed) or (isinstance(value, bool) and bool not in allowed):
            raise StudyError(
                f"tune.sampler.{key}: must be {annotation} for {kind}, but got {value!r}"
            )
        if key in _POSITIVE.get(kind, ()) and isinstance(value, int | float) and not value > 0:
            raise StudyError(f"tune.sampler.{key}: must be > 0 for {kind}, but got {value!r}")


def make_sampler(spec: SamplerSpec) -> optuna.samplers.BaseSampler:
    """The sampler of a ``tune.sampler`` section; bad options are one-line errors."""
    import optuna

    if spec.type == "gp":
        import importlib.util

        if importlib.util.find_spec("torch") is None:
            raise StudyError(
                "tune.sampler.type: gp needs PyTorch, which is not installed; "
                "install it with pip install 'curvtrack[gp]', or use tpe"
            )
    class_name, defaults = _SAMPLERS[spec.type]
    cls = getattr(optuna.samplers, class_name)
    options = {**defaults, **(spec.options or {})}
    _check_options(cls, spec.type, options)
    with warnings.catch_warnings():
        # Several samplers are marked experimental; using them is the user's explicit choice.
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        try:
            sampler: optuna.samplers.BaseSampler = cls(seed=spec.seed, **options)
        except (TypeError, ValueError) as exc:
            message = " ".join(str(exc).split())
            raise StudyError(f"tune.sampler: bad option for {spec.type}: {message}") from None
    return sampler


#: Trials of a rehearsal past a sampler's startup trials (its random ones): its model then
#: proposes twice. At most this many in all, whatever the startup count.
_REHEARSAL_MODEL_TRIALS = 2
_REHEARSAL_MAX_TRIALS = 40
#: The startup trials of the samplers that have them, unless a study sets
#: ``n_startup_trials`` (TPE's and GP's default).
_DEFAULT_STARTUP_TRIALS = 10


def rehearse(
    spec: SamplerSpec,
    distributions: Mapping[str, Any],
    directions: Sequence[Literal["minimize", "maximize"]],
    constraints: int,
) -> None:
    """Run the sampler of ``spec`` on a study in memory, with made-up values, past its
    startup trials; an option it fails on is a one-line error here.

    Optuna checks some options only when it first uses them, in the sampler's model: a
    TPE ``gamma`` that is no function, a CMA-ES ``x0`` that is no mapping or a
    ``popsize`` of 0. In the real study that was a traceback in the middle of the tuning,
    with the trial being asked left running in the storage. Costs a few tens of
    milliseconds for TPE (the tracker is not run).
    """
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)  # no word of the study in memory
    startup = (spec.options or {}).get("n_startup_trials", _DEFAULT_STARTUP_TRIALS)
    if isinstance(startup, bool) or not isinstance(startup, int):
        startup = _DEFAULT_STARTUP_TRIALS  # _check_options names the bad type
    trials = min(max(startup, 0) + _REHEARSAL_MODEL_TRIALS, _REHEARSAL_MAX_TRIALS)
    with warnings.catch_warnings():
        # The real sampler gives its warnings (a deprecated option, constraints a sampler
        # does not use) once; the rehearsal's would repeat them.
        warnings.simplefilter("ignore")
        sampler = make_sampler(spec)
        study = optuna.create_study(
            storage=optuna.storages.InMemoryStorage(), sampler=sampler, directions=directions
        )
        try:
            for k in range(trials):
                trial = study.ask(fixed_distributions=dict(distributions))
                for c in range(constraints):
                    trial.set_constraint(f"c{c}", (-1.0) ** (k + c))  # feasible or not
                # Values that differ, so that a model has an order to learn.
                study.tell(trial, [float((7 * k + 3 * d) % 11) for d in range(len(directions))])
        except (KeyboardInterrupt, StudyError):
            raise
        except Exception as exc:  # any error of Optuna's sampler: reported, not hidden
            message = " ".join(f"{type(exc).__name__}: {exc}".split())
            raise StudyError(
                f"tune.sampler: {spec.type} with the options {dict(spec.options or {})} fails "
                f"on trial {k + 1} of a rehearsal in memory, before any run: {message}"
            ) from None
