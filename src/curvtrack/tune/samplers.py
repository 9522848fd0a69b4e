"""Optuna samplers by name: one small builder per sampler type."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from curvtrack.sweep.designs import StudyError
from curvtrack.tune.spec import SamplerSpec

if TYPE_CHECKING:
    import optuna

__all__ = ["make_sampler"]


def _tpe(seed: int | None, options: dict[str, Any]) -> optuna.samplers.BaseSampler:
    import optuna

    # multivariate TPE models the parameters jointly, which the tracker's limits need.
    options.setdefault("multivariate", True)
    return optuna.samplers.TPESampler(seed=seed, **options)


def _nsga2(seed: int | None, options: dict[str, Any]) -> optuna.samplers.BaseSampler:
    import optuna

    return optuna.samplers.NSGAIISampler(seed=seed, **options)


def _gp(seed: int | None, options: dict[str, Any]) -> optuna.samplers.BaseSampler:
    import importlib.util

    import optuna

    if importlib.util.find_spec("torch") is None:
        raise StudyError(
            "tune.sampler.type: gp needs PyTorch, which is not installed; "
            "install it with pip install 'curvtrack[gp]', or use tpe"
        )
    # The tracker is deterministic: no observation noise to model.
    options.setdefault("deterministic_objective", True)
    return optuna.samplers.GPSampler(seed=seed, **options)


def _cmaes(seed: int | None, options: dict[str, Any]) -> optuna.samplers.BaseSampler:
    import optuna

    return optuna.samplers.CmaEsSampler(seed=seed, **options)


def _random(seed: int | None, options: dict[str, Any]) -> optuna.samplers.BaseSampler:
    import optuna

    return optuna.samplers.RandomSampler(seed=seed, **options)


def _qmc(seed: int | None, options: dict[str, Any]) -> optuna.samplers.BaseSampler:
    import optuna

    options.setdefault("scramble", True)
    return optuna.samplers.QMCSampler(seed=seed, **options)


_BUILDERS: dict[str, Callable[[int | None, dict[str, Any]], optuna.samplers.BaseSampler]] = {
    "tpe": _tpe,
    "nsga2": _nsga2,
    "gp": _gp,
    "cmaes": _cmaes,
    "random": _random,
    "qmc": _qmc,
}


def make_sampler(spec: SamplerSpec) -> optuna.samplers.BaseSampler:
    """The sampler of a ``tune.sampler`` section; bad options are one-line errors."""
    import optuna

    builder = _BUILDERS[spec.type]
    with warnings.catch_warnings():
        # Several samplers are marked experimental; using them is the user's explicit choice.
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        try:
            return builder(spec.seed, dict(spec.options or {}))
        except TypeError as exc:
            raise StudyError(f"tune.sampler: bad option for {spec.type}: {exc}") from None
