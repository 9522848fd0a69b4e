"""``curvtrack autotune``: tune every Table 1 parameter for a new path, in one command.

The search space (documented in the README) spans the paper's values widely; the goal is
the fewest steps subject to the maximum position error and full coverage.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

from curvtrack._numbers import MAX_LENGTH
from curvtrack.config import ConfigError, check_reach, config_from_dict
from curvtrack.sweep.designs import StudyError
from curvtrack.sweep.study import Study, load_yaml, study_from_dict
from curvtrack.tune.spec import check_sampler_seed

__all__ = ["AUTOTUNE_RANGES", "MIN_COVERAGE", "autotune_study"]

_RANGES: dict[str, dict[str, Any]] = {
    "tracker.position_error_limit": {"low": 0.1, "high": 1.5, "scale_by_max_error": True},
    "tracker.tangential_error_limit_deg": {"low": 1.0, "high": 15.0},
    "tracker.speed_ratio_limit": {"low": 2.0, "high": 200.0, "log": True},
    "tracker.increment_large_deg": {"low": 1.0, "high": 4.0},
    "tracker.increment_small_deg": {"low": 0.1, "high": 1.0},
    "tracker.curvature_limit": {"low": 1e-4, "high": 1e-2, "log": True},
    "tracker.curvature_rate_limit": {"low": 1e-7, "high": 1e-2, "log": True},
    "tracker.theta_gain": {"low": 0.1, "high": 1.0},
}
#: The search space: every Table 1 parameter. A range with ``scale_by_max_error`` is in
#: multiples of the --max-error bound. Read-only: it is what autotune searches, and the
#: README's table states it.
AUTOTUNE_RANGES: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {key: MappingProxyType(spec) for key, spec in _RANGES.items()}
)
#: "Full coverage": the run must traverse this fraction of the reachable path. Runs that end
#: at the workspace boundary stop a fraction of a millimetre short of it.
MIN_COVERAGE = 0.99


def _is_track_config(data: Any) -> bool:
    return isinstance(data, dict) and "path" in data and "mechanism" in data


def _number_text(value: float) -> str:
    """``value``'s shortest text that reads back as it, without a trailing ``.0``."""
    text = repr(float(value))
    return text[:-2] if text.endswith(".0") else text


def autotune_study(
    source: str | Path, *, max_error: float, trials: int = 200, seed: int = 0
) -> Study:
    """A tuned study for a track config, or for a path config on the paper's arm."""
    source = Path(source)
    if not 0 < max_error <= MAX_LENGTH:
        # Past 1e9 mm the ranges scaled by it overflow (and no arm is that long).
        raise StudyError(f"--max-error: `0 < max_error <= 1e9` must hold (mm), but got {max_error}")
    check_sampler_seed(seed, "--seed")
    data, _ = load_yaml(source, "file")
    parameters = {}
    for key, spec in AUTOTUNE_RANGES.items():
        spec = dict(spec)
        if spec.pop("scale_by_max_error", False):
            # Within the settings' scale of lengths (the high end of a huge --max-error).
            high = min(spec["high"] * max_error, MAX_LENGTH)
            spec = {**spec, "low": spec["low"] * max_error, "high": high}
        parameters[key] = spec
    if isinstance(data, dict) and {"base", "parameters"} & set(data):
        raise StudyError(
            f"{source}: this is a study file; autotune takes a track config or a path "
            "config (tune a study with `curvtrack tune`)"
        )
    if _is_track_config(data):
        base, paths = str(source.resolve()), None
    else:
        from curvtrack.config import packaged_config

        base, paths = str(packaged_config("paper_table1")), [str(source.resolve())]
    study: dict[str, Any] = {
        "name": f"autotune_{source.stem}",
        "base": base,
        "parameters": parameters,
        "tune": {
            "objectives": [{"metric": "steps", "direction": "minimize"}],
            "constraints": [
                # Its shortest exact digits: ``:g`` kept six (1234567.89 became 1.23457e+06).
                f"max_position_error <= {_number_text(max_error)}",
                f"coverage >= {MIN_COVERAGE:g}",
            ],
            "sampler": {"type": "tpe", "seed": seed},
            "trials": trials,
            "aggregate": "worst",
        },
    }
    if paths is not None:
        study["paths"] = paths
    # Errors in the terms of the file given: the study made of it has keys the user never
    # wrote (its ``base``, its ``paths[0]``; a path config is a track config's ``path``).
    inner = ("paths[0]: ", "path: ") if paths is not None else ("base: ",)

    def own_terms(text: str) -> StudyError:
        for prefix in inner:
            text = text.removeprefix(prefix)
        # The study names the file by its absolute path, which the message gives already.
        text = text.removeprefix(f"{source.resolve()}: ")
        return StudyError(f"{source}: {text}")

    try:
        built = study_from_dict(study, source=source.resolve().parent / "autotune.yaml")
    except StudyError as exc:
        raise own_terms(str(exc)) from None
    # A path out of the arm's reach, said before any trial (tuning would say it too, of
    # its own study's paths).
    for _, path in built.paths:
        try:
            check_reach(config_from_dict(built.config_for({}, path)))
        except ConfigError as exc:
            raise own_terms(str(exc)) from None
    return built
