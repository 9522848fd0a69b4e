"""Study files: a base track config, the parameters to vary, a design, and paths.

.. code-block:: yaml

    name: limits-grid
    base: ../configs/paper_table1.yaml      # a track config, relative to this file
    design: {type: grid}                    # grid | random | sobol | lhs | list
    parameters:
      tracker.position_error_limit: [3, 5, 10]
      tracker.curvature_limit: {low: 0.0005, high: 0.003, log: true, num: 6}
    paths: [../configs/paths/sine.yaml]     # optional: every setting on every path
    metric: steps                           # what "best" means in the printed summary
    direction: minimize

Expanding a study gives one :class:`RunSpec` per setting and path: the fully resolved
track config and its content hash, the ``run_id`` that makes resume possible.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from curvtrack.config import (
    ConfigError,
    apply_overrides,
    config_from_dict,
    load_path_config,
    load_track_config,
)
from curvtrack.sweep.designs import (
    Categorical,
    Design,
    ListDesign,
    Parameter,
    StudyError,
    Value,
    parse_design,
    parse_parameter,
)

__all__ = ["METRICS", "RunSpec", "Study", "load_study", "run_id_of"]

#: The summary metrics of a track run, as the results table has them.
METRICS = (
    "steps",
    "corrections",
    "corrections_lambda",
    "corrections_mu",
    "switches",
    "max_position_error",
    "overshoot_pct",
    "rms_position_error",
    "max_tangential_error_deg",
    "coverage",
    "termination",
)

_TOP_KEYS = ("name", "base", "design", "parameters", "paths", "metric", "direction", "tune")


def run_id_of(resolved: Mapping[str, Any]) -> str:
    """A content hash of a resolved config: equal configs, equal ids, in any process."""
    text = json.dumps(resolved, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True, kw_only=True)
class RunSpec:
    """One run of a study: a setting on a path."""

    run_id: str
    point: Mapping[str, Value]
    path: str
    config: Mapping[str, Any] | None  # the resolved track config; None if it is invalid
    error: str = ""  # why the config is invalid


@dataclass(frozen=True, kw_only=True)
class Study:
    """A parsed, validated study file."""

    name: str
    source: Path | None
    text_hash: str
    base: Mapping[str, Any]
    paths: tuple[tuple[str, Mapping[str, Any]], ...]
    parameters: tuple[Parameter, ...]
    design: Design
    metric: str = "steps"
    direction: str = "minimize"
    tune: Mapping[str, Any] | None = None
    _points: list[dict[str, Value]] = field(default_factory=list, repr=False)

    @property
    def parameter_names(self) -> list[str]:
        """The varied keys: the parameters, and those a list design's runs set."""
        names = [p.name for p in self.parameters]
        if isinstance(self.design, ListDesign):
            for point in self.points():
                names.extend(k for k in point if k not in names)
        return names

    def points(self) -> list[dict[str, Value]]:
        if not self._points:
            self._points.extend(self.design.points(self.parameters))
        return self._points

    def config_for(self, point: Mapping[str, Value], path: Mapping[str, Any]) -> dict[str, Any]:
        """The raw config of one run: the base, on ``path``, with ``point`` applied."""
        data = copy.deepcopy(dict(self.base))
        if path is not self.base.get("path"):
            data["path"] = copy.deepcopy(dict(path))
            mech = data["mechanism"]
            if "lambda0_deg" in mech:
                # The base pose belongs to the base path: on another path start at its start,
                # on the elbow branch the base pose is on.
                mu0 = mech.pop("mu0_deg")
                mech.pop("lambda0_deg")
                mech["elbow"] = "positive" if math.sin(math.radians(mu0)) >= 0 else "negative"
        return apply_overrides(data, dict(point))

    def expand(self) -> list[RunSpec]:
        """Every setting on every path, each resolved and hashed (see :meth:`iter_specs`)."""
        return list(self.iter_specs())

    def iter_specs(self) -> Iterator[RunSpec]:
        """:meth:`expand` one run at a time, in the same order, so that a sweep can start
        the first runs while the rest expand.

        The base config on each path is validated once; a setting that varies only tracker
        keys is then checked by :class:`~curvtrack.settings.TrackerSettings` alone and its
        resolved config built by replacing those values, hashed from the pre-serialised
        rest. Anything else (another key, a value that needs coercion or fails a check)
        takes the full validation, which gives the same resolved config and id.
        """
        templates = [(name, path, _Template.of(self, path)) for name, path in self.paths]
        for point in self.points():
            for path_name, path, template in templates:
                if template is not None:
                    quick = template.resolve(point)
                    if quick is not None:
                        run_id, resolved = quick
                        yield RunSpec(run_id=run_id, point=point, path=path_name, config=resolved)
                        continue
                raw = self.config_for(point, path)
                try:
                    resolved = config_from_dict(raw, origin=f"{self.name}").resolved()
                except ConfigError as exc:
                    yield RunSpec(
                        run_id=run_id_of(raw),
                        point=point,
                        path=path_name,
                        config=None,
                        error=str(exc),
                    )
                    continue
                yield RunSpec(
                    run_id=run_id_of(resolved), point=point, path=path_name, config=resolved
                )


_TRACKER_PREFIX = "tracker."


class _Template:
    """The resolved config of the base on one path, ready to take tracker values.

    ``resolve`` gives the same resolved config and ``run_id`` as the full validation
    (``tests/test_sweep_speed.py`` compares the two), or None when it cannot be sure.
    """

    def __init__(self, resolved: dict[str, Any]) -> None:
        from curvtrack.config import _TRACKER_MODEL, TRACKER_KEYS

        self.resolved = resolved
        self.tracker: dict[str, Any] = resolved["tracker"]
        keys = sorted(resolved)
        before = [k for k in keys if k < "tracker"]
        after = [k for k in keys if k > "tracker"]

        def dumps(value: Any) -> str:
            return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=True)

        prefix = "{" + "".join(f"{dumps(k)}:{dumps(resolved[k])}," for k in before)
        self.head = hashlib.sha256((prefix + '"tracker":').encode())
        self.tail = "".join(f",{dumps(k)}:{dumps(resolved[k])}" for k in after) + "}"
        # The accepted type and the canonical form of each tracker key's values.
        self.kinds: dict[str, Any] = {}
        for key in TRACKER_KEYS:
            annotation = _TRACKER_MODEL.model_fields[key].annotation
            if annotation is float:
                self.kinds[key] = float
            elif annotation is int:
                self.kinds[key] = int
            else:
                self.kinds[key] = frozenset(str(e.value) for e in annotation)  # type: ignore[union-attr]

    @staticmethod
    def of(study: Study, path: Mapping[str, Any]) -> _Template | None:
        try:
            resolved = config_from_dict(study.config_for({}, path), origin=study.name).resolved()
        except ConfigError:
            return None
        if not isinstance(resolved.get("tracker"), dict):
            return None
        return _Template(resolved)

    def resolve(self, point: Mapping[str, Value]) -> tuple[str, dict[str, Any]] | None:
        from curvtrack.settings import TrackerSettings

        tracker = dict(self.tracker)
        for dotted, value in point.items():
            if not dotted.startswith(_TRACKER_PREFIX):
                return None
            key = dotted[len(_TRACKER_PREFIX) :]
            kind = self.kinds.get(key)
            if kind is None:
                return None
            if kind is float:
                if type(value) is not float and type(value) is not int:
                    return None
                value = float(value)
                if not math.isfinite(value):
                    return None
            elif kind is int:
                if type(value) is not int:
                    return None
            elif type(value) is not str or value not in kind:
                return None
            tracker[key] = value
        try:
            TrackerSettings(**tracker)
        except (ValueError, TypeError):
            return None
        digest = self.head.copy()
        text = json.dumps(tracker, sort_keys=True, separators=(",", ":"), allow_nan=True)
        digest.update((text + self.tail).encode())
        return digest.hexdigest()[:16], {**self.resolved, "tracker": tracker}


def _load_yaml(source: Path) -> tuple[Any, str]:
    try:
        text = source.read_text()
    except FileNotFoundError:
        raise StudyError(f"{source}: no such study file") from None
    except OSError as exc:
        raise StudyError(f"{source}: cannot read: {exc.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise StudyError(f"{source}: malformed YAML{where}: {problem}") from None
    return data, text


def load_study(source: str | Path) -> Study:
    """Read and validate a study file; raise :class:`StudyError` with a one-line message."""
    source = Path(source)
    data, text = _load_yaml(source)
    if data is None:
        raise StudyError(f"{source}: the study file is empty")
    if not isinstance(data, Mapping):
        raise StudyError(
            f"{source}: the top level must be a mapping, but got {type(data).__name__}"
        )
    return study_from_dict(data, source=source, text=text)


def study_from_dict(
    data: Mapping[str, Any], *, source: Path | None = None, text: str | None = None
) -> Study:
    """A study from its mapping form; relative files resolve against ``source``'s folder."""
    unknown = sorted(set(data) - set(_TOP_KEYS))
    if unknown:
        raise StudyError(f"unknown key {unknown[0]!r}; valid keys: {', '.join(_TOP_KEYS)}")
    folder = source.parent if source is not None else Path.cwd()
    name = data.get("name", source.stem if source is not None else "study")
    if not isinstance(name, str) or not name or "/" in name:
        raise StudyError(f"name: must be a non-empty string without '/', but got {name!r}")
    if "base" not in data:
        raise StudyError("base: a study needs a base track config, but got none")
    base_file = data["base"]
    if not isinstance(base_file, str):
        raise StudyError(f"base: must be a file name, but got {base_file!r}")
    try:
        base = load_track_config(folder / base_file).resolved()
    except ConfigError as exc:
        raise StudyError(f"base: {exc}") from None

    paths: list[tuple[str, Mapping[str, Any]]] = []
    path_files = data.get("paths")
    if path_files is None:
        paths.append((str(base["path"].get("name") or base["path"]["type"]), base["path"]))
    else:
        if not isinstance(path_files, list) or not path_files:
            raise StudyError(
                f"paths: must be a non-empty list of path files, but got {path_files!r}"
            )
        for k, item in enumerate(path_files):
            if not isinstance(item, str):
                raise StudyError(f"paths[{k}]: must be a file name, but got {item!r}")
            try:
                resolved = load_path_config(folder / item).resolved()
            except ConfigError as exc:
                raise StudyError(f"paths[{k}]: {exc}") from None
            path_name = str(resolved.get("name") or Path(item).stem)
            if any(path_name == p for p, _ in paths):
                raise StudyError(f"paths[{k}]: two paths are named {path_name!r}; give them names")
            paths.append((path_name, resolved))

    raw_params = data.get("parameters") or {}
    if not isinstance(raw_params, Mapping):
        raise StudyError(f"parameters: must be a mapping of dotted keys, but got {raw_params!r}")
    parameters = tuple(parse_parameter(str(k), v) for k, v in raw_params.items())
    design = parse_design(data.get("design", {"type": "grid"}))

    metric = data.get("metric", "steps")
    numeric = [m for m in METRICS if m != "termination"]
    if metric not in numeric:
        raise StudyError(f"metric: unknown metric {metric!r}; valid metrics: {', '.join(numeric)}")
    direction = data.get("direction", "minimize")
    if direction not in ("minimize", "maximize"):
        raise StudyError(f"direction: must be minimize or maximize, but got {direction!r}")
    tune = data.get("tune")
    if tune is not None and not isinstance(tune, Mapping):
        raise StudyError(f"tune: must be a mapping, but got {tune!r}")

    study = Study(
        name=name,
        source=source,
        text_hash=hashlib.sha256((text or yaml.safe_dump(dict(data))).encode()).hexdigest(),
        base=base,
        paths=tuple(paths),
        parameters=parameters,
        design=design,
        metric=metric,
        direction=direction,
        tune=tune,
    )
    _check_keys(study)
    return study


def _probe(study: Study, name: str) -> Value:
    """A value of parameter ``name`` that the study would use, to check the key with."""
    for p in study.parameters:
        if p.name == name:
            return p.values[0] if isinstance(p, Categorical) else p.from_unit(0.0)
    return next(p for p in study.points() if name in p)[name]


def _check_keys(study: Study) -> None:
    """Every varied key must exist in a track config: probe it on the base config."""
    for name in study.parameter_names:
        raw = study.config_for({name: _probe(study, name)}, study.paths[0][1])
        try:
            config_from_dict(raw, origin=study.name)
        except ConfigError as exc:
            message = str(exc)
            if "unknown key" in message or "not a valid" in message:
                raise StudyError(f"parameters.{name}: {message}") from None
