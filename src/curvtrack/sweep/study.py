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
import dataclasses
import functools
import hashlib
import itertools
import json
import math
import operator
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from curvtrack.config import (
    ConfigError,
    apply_overrides,
    config_from_dict,
    config_text,
    load_path_config,
    load_track_config,
    no_such_file,
    parse_yaml_text,
    plain_name_problem,
    require_file_path,
)
from curvtrack.sweep.designs import (
    Categorical,
    Design,
    ListDesign,
    Parameter,
    Range,
    StudyError,
    Value,
    check_varied_keys,
    parse_design,
    parse_parameter,
    unknown_keys,
)

__all__ = [
    "METRICS",
    "RUN_COLUMNS",
    "Expansion",
    "QuickRuns",
    "RunSpec",
    "Study",
    "load_study",
    "run_id_of",
]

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

#: A run's columns of a results table after its ``run_id``, path and parameters, in order:
#: a sweep's table and a tuning's ``trials.csv`` alike.
RUN_COLUMNS = ("status", "error", "engine", *METRICS, "wall_time_s", "config")

_TOP_KEYS = ("name", "base", "design", "parameters", "paths", "metric", "direction", "tune")


def run_id_of(resolved: Mapping[str, Any]) -> str:
    """A content hash of a resolved config: equal configs, equal ids, in any process."""
    return hashlib.sha256(config_text(resolved).encode()).hexdigest()[:16]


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
    # A cache of the design's points: not part of what the study is (two studies of one
    # file were unequal once one had made them).
    _points: list[dict[str, Value]] = field(default_factory=list, repr=False, compare=False)

    @property
    def parameter_names(self) -> list[str]:
        """The varied keys: the parameters, and those a list design's runs set."""
        names = [p.name for p in self.parameters]
        if isinstance(self.design, ListDesign):
            for point in self.points():
                names.extend(k for k in point if k not in names)
        return names

    def points(self) -> list[dict[str, Value]]:
        """The design's settings, made on first use (tuning never makes them): a design
        of more runs than :data:`~curvtrack.sweep.designs.MAX_RUNS` is an error first."""
        if not self._points:
            too_many = self.design.size_problem(self.parameters, len(self.paths))
            if too_many is not None:
                raise StudyError(too_many)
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
        """:meth:`expand_columns`, one :class:`RunSpec` (with its resolved config) a run."""
        expansion = self.expand_columns()
        points = self.points()
        configs = list(expansion.configs)
        for block in expansion.quick:
            for j, k in enumerate(block.rows):
                configs[k] = block.config(j)
        for k, run_id in enumerate(expansion.run_ids):
            yield RunSpec(
                run_id=run_id,
                point=points[expansion.points[k]],
                path=expansion.paths[k],
                config=configs[k],
                error=expansion.errors[k],
            )

    def expand_columns(self) -> Expansion:
        """Every setting on every path (setting by setting, the paths within each), column
        by column: what a sweep of many runs needs without a config object per run.

        The base config on each path is validated once; the settings that vary only
        tracker keys are then checked a column at a time by the checks of
        :class:`~curvtrack.settings.TrackerSettings`, and their resolved configs kept as the
        path's template and the tracker values (a :class:`QuickRuns` block), hashed from the
        pre-serialised rest. Anything else (another key, a value that needs coercion or
        fails a check) takes the full validation, which gives the same resolved config and
        id (``tests/test_sweep_speed.py`` compares the two).
        """
        return Expansion.join(list(self.iter_columns(len(self.points()) or 1)))

    def iter_columns(self, size: int, first: int | None = None) -> Iterator[Expansion]:
        """:meth:`expand_columns` a chunk of settings at a time, so that a sweep can run the
        first runs while the rest expand: ``first`` settings (default ``size``), then twice
        as many each time up to ``size`` (each chunk's runs keep the threads busy while
        the next, larger chunk expands)."""
        points = self.points()
        templates = [_Template.of(self, path) for _, path in self.paths]
        start, step = 0, first or size
        while True:
            stop = min(len(points), start + step)
            yield self._expand_range(start, stop, templates)
            if stop >= len(points):
                break
            start, step = stop, min(2 * step, size)

    def _expand_range(self, start: int, stop: int, templates: list[_Template | None]) -> Expansion:
        points = self.points()[start:stop]
        n_paths = len(self.paths)
        size = len(points) * n_paths
        offset = start * n_paths
        own_ids = [""] * size
        errors = [""] * size
        configs: list[Mapping[str, Any] | None] = [None] * size
        quick: list[QuickRuns] = []
        keys = tuple(p.name for p in self.parameters) if self.design.keys_are_parameters else None
        for p, ((path_name, path), template) in enumerate(zip(self.paths, templates, strict=True)):
            taken: set[int] = set()
            if template is not None:
                block = template.resolve_many(path_name, points, p, n_paths, keys)
                if block.rows:
                    quick.append(block)
                    if len(block.rows) == len(points):
                        continue  # the block takes every run on this path
                    taken = set(block.rows)
            for i, point in enumerate(points):
                k = i * n_paths + p
                if k in taken:
                    continue
                raw = self.config_for(point, path)
                try:
                    resolved = config_from_dict(raw, origin=f"{self.name}").resolved()
                except ConfigError as exc:
                    own_ids[k], errors[k] = run_id_of(raw), str(exc)
                    continue
                own_ids[k], configs[k] = run_id_of(resolved), resolved
        return Expansion(
            own_ids=own_ids,
            paths=[name for name, _ in self.paths] * len(points),
            points=[i for i in range(start, start + len(points)) for _ in range(n_paths)],
            errors=errors,
            configs=configs,
            quick=tuple(block.shifted(offset) for block in quick),
            offset=offset,
        )


def _put(column: list[Any], block: QuickRuns, values: list[Any], offset: int) -> None:
    """``column[k - offset] = values[j]`` for the block's run ``k = block.rows[j]``."""
    if block.contiguous and block.rows:
        start = block.rows[0] - offset
        column[start : start + len(values)] = values
        return
    for k, value in zip(block.rows, values, strict=True):
        column[k - offset] = value


@dataclass(frozen=True, kw_only=True)
class Expansion:
    """Every run of a study as columns, in design order (setting by setting, the paths
    within each): what :meth:`Study.expand` gives, without a config object per run.

    The run ids of the quick blocks are made when first asked for (:attr:`run_ids`): a
    sweep queues their runs on the compiled loop first, from their settings alone.
    """

    #: The run id of each run that is not in a quick block (empty for those that are).
    own_ids: list[str]
    paths: list[str]
    points: list[int]  # each run's index in ``Study.points()``
    errors: list[str]  # why the run's config is invalid; empty for a valid one
    #: The resolved config of each run that is neither invalid nor in a quick block.
    configs: list[Mapping[str, Any] | None]
    quick: tuple[QuickRuns, ...]
    #: The index of the first run in the whole study (a chunk of :meth:`Study.iter_columns`
    #: has its runs from here on; its blocks' ``rows`` are indices in the whole study).
    offset: int = 0

    @staticmethod
    def join(parts: list[Expansion]) -> Expansion:
        """One expansion of consecutive chunks (their runs' indices already global)."""
        if len(parts) == 1:
            return parts[0]
        return Expansion(
            own_ids=[v for part in parts for v in part.own_ids],
            paths=[v for part in parts for v in part.paths],
            points=[v for part in parts for v in part.points],
            errors=[v for part in parts for v in part.errors],
            configs=[v for part in parts for v in part.configs],
            quick=tuple(block for part in parts for block in part.quick),
            offset=parts[0].offset,
        )

    @functools.cached_property
    def run_ids(self) -> list[str]:
        """Each run's ``run_id``, in order."""
        ids = list(self.own_ids)
        for block in self.quick:
            _put(ids, block, block.run_ids, self.offset)
        return ids

    def config_texts(self) -> list[str]:
        """Each run's :func:`~curvtrack.config.config_text` (empty for an invalid run), in
        order: the quick blocks' from their templates, without a config object."""
        texts = ["" if config is None else config_text(config) for config in self.configs]
        for block in self.quick:
            _put(texts, block, block.texts, self.offset)
        return texts

    def config(self, k: int) -> Mapping[str, Any] | None:
        """The resolved config of the study's run ``k`` (None for an invalid one)."""
        local = k - self.offset
        if self.configs[local] is not None or self.errors[local]:
            return self.configs[local]
        for block in self.quick:
            j = block.position(k)
            if j is not None:
                return block.config(j)
        raise IndexError(f"run {k} is in no block")  # pragma: no cover - every run is


@dataclass(frozen=True, kw_only=True)
class QuickRuns:
    """The runs on one path whose settings vary tracker values only and pass their checks.

    Their resolved configs are the path's template with other tracker values: kept as one
    column a tracker key (``tracker``), not as a config per run. The tracker section's JSON
    of each run (``texts``) and its ``run_id`` are made when first asked for: the compiled
    loop needs only the values, and a sweep starts it on them first.
    """

    path: str
    template: _Template
    rows: list[int]  # the runs' indices in the expansion
    tracker: dict[str, list[Any]]  # every tracker key, one value a run
    #: The runs in groups of the same varied keys: each group's end, and its varied keys.
    groups: tuple[tuple[int, tuple[str, ...]], ...]

    @functools.cached_property
    def texts(self) -> list[str]:
        """Each run's config text, ``json.dumps(self.config(j), sort_keys=True,
        separators=(",", ":"))``, made from the pre-serialised rest: joined once, for the
        run id (its hash) and for the table's ``config``."""
        texts: list[str] = []
        start = 0
        for stop, varied in self.groups:
            columns = (
                self.tracker  # one group: all of it
                if start == 0 and stop == len(self.rows)
                else {key: values[start:stop] for key, values in self.tracker.items()}
            )
            texts.extend(self.template.texts(columns, varied))
            start = stop
        return texts

    @functools.cached_property
    def run_ids(self) -> list[str]:
        """Each run's ``run_id``: the hash of its text (:attr:`texts`)."""
        sha256 = hashlib.sha256
        return [digest.hexdigest()[:16] for digest in map(sha256, map(str.encode, self.texts))]

    @functools.cached_property
    def contiguous(self) -> bool:
        """Whether the block's runs are consecutive runs of the study, in order (one path,
        one set of varied keys): its columns then go into the study's by slicing. Runs in
        groups of other varied keys (a list design) are in the block group by group."""
        rows = self.rows
        return not rows or rows == list(range(rows[0], rows[0] + len(rows)))

    def shifted(self, offset: int) -> QuickRuns:
        """The block with its runs' indices moved by ``offset`` (a chunk's first run)."""
        if not offset:
            return self
        return dataclasses.replace(self, rows=[k + offset for k in self.rows])

    @functools.cached_property
    def _positions(self) -> dict[int, int]:
        return {r: j for j, r in enumerate(self.rows)}

    def position(self, k: int) -> int | None:
        """The block's position of the study's run ``k``; None if it is not in the block."""
        return self._positions.get(k)

    def config(self, j: int) -> dict[str, Any]:
        """The resolved config of the block's run ``j``."""
        tracker = {key: column[j] for key, column in self.tracker.items()}
        return {**self.template.resolved, "tracker": tracker}


_TRACKER_PREFIX = "tracker."

#: The templates made in this process, by the JSON of their base and path (see
#: :meth:`_Template.of`).
_TEMPLATES: dict[str, _Template | None] = {}


def _pick(values: list[Any], chosen: list[int]) -> list[Any]:
    """``values`` at ``chosen`` (increasing indices); the list itself when that is all."""
    if len(chosen) == len(values):
        return values
    return [values[j] for j in chosen]


class _Template:
    """The resolved config of the base on one path, ready to take tracker values."""

    def __init__(self, resolved: dict[str, Any]) -> None:
        from curvtrack.config import _TRACKER_MODEL, TRACKER_KEYS

        self.resolved = resolved
        self.tracker: dict[str, Any] = resolved["tracker"]
        keys = sorted(resolved)
        before = [k for k in keys if k < "tracker"]
        after = [k for k in keys if k > "tracker"]
        prefix = "{" + "".join(f"{config_text(k)}:{config_text(resolved[k])}," for k in before)
        self.head_text = prefix + '"tracker":'
        self.tail = "".join(f",{config_text(k)}:{config_text(resolved[k])}" for k in after) + "}"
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
        """The template of ``study``'s base on ``path`` (None when the fast path cannot
        take it), kept for the process by the base and the path: validating the config
        costs more than the rest of a small sweep's start."""
        own = path is study.base.get("path")  # the base's own path keeps its pose
        key = json.dumps([study.base, path, own], sort_keys=True, default=str)
        if key not in _TEMPLATES:
            if len(_TEMPLATES) >= 32:
                _TEMPLATES.pop(next(iter(_TEMPLATES)))
            _TEMPLATES[key] = _Template._make(study, path)
        return _TEMPLATES[key]

    @staticmethod
    def _make(study: Study, path: Mapping[str, Any]) -> _Template | None:
        try:
            resolved = config_from_dict(study.config_for({}, path), origin=study.name).resolved()
        except ConfigError:
            return None
        if not isinstance(resolved.get("tracker"), dict):
            return None
        return _Template(resolved)

    def _canonical(self, key: str, values: list[Any]) -> tuple[list[Any], list[bool] | None]:
        """Each value in the form the full validation gives it, and whether it can be taken
        here without that validation (the right type, finite): None when every one can."""
        kind = self.kinds[key]
        types = set(map(type, values))
        if kind is float:
            if types <= {float} and np.isfinite(values).all():
                return values, None  # a range's values: finite floats
            ok = [(type(v) is float or type(v) is int) and math.isfinite(v) for v in values]
            return [float(v) if good else v for v, good in zip(values, ok, strict=True)], ok
        if kind is int:
            return values, None if types <= {int} else [type(v) is int for v in values]
        if types <= {str} and set(values) <= kind:
            return values, None
        return values, [type(v) is str and v in kind for v in values]

    def resolve_many(
        self,
        path_name: str,
        points: list[dict[str, Value]],
        column: int,
        n_paths: int,
        point_keys: tuple[str, ...] | None = None,
    ) -> QuickRuns:
        """The block of ``points`` that this template takes (the others are left to the
        full validation); run ``i`` of the points is run ``i * n_paths + column``.
        ``point_keys``: every point's keys, when the design gives them all the same."""
        from curvtrack.settings import valid_settings

        groups: dict[tuple[str, ...], list[int]] = {}
        if point_keys is not None:
            groups[point_keys] = list(range(len(points)))
        else:
            for i, point in enumerate(map(tuple, points)):
                groups.setdefault(point, []).append(i)
        rows: list[int] = []
        tracker: dict[str, list[Any]] = {key: [] for key in self.kinds}
        kept: list[tuple[int, tuple[str, ...]]] = []
        for dotted, members in groups.items():
            keys = [d[len(_TRACKER_PREFIX) :] for d in dotted if d.startswith(_TRACKER_PREFIX)]
            if len(keys) != len(dotted) or any(key not in self.kinds for key in keys):
                continue
            ok: list[bool] | None = None  # None: every member's values can be taken
            varied: dict[str, list[Any]] = {}
            taken = points if len(members) == len(points) else [points[i] for i in members]
            for key, name in zip(keys, dotted, strict=True):
                values, good = self._canonical(key, list(map(operator.itemgetter(name), taken)))
                varied[key] = values
                if good is not None:
                    ok = good if ok is None else [a and b for a, b in zip(ok, good, strict=True)]
            keep = list(range(len(members))) if ok is None else [j for j, g in enumerate(ok) if g]
            columns = {
                key: _pick(varied[key], keep) if key in varied else [base] * len(keep)
                for key, base in self.tracker.items()
            }
            valid = valid_settings(columns)
            if not valid.all():
                chosen = np.flatnonzero(valid).tolist()
                keep = [keep[j] for j in chosen]
                columns = {key: _pick(values, chosen) for key, values in columns.items()}
            for key, values in columns.items():
                tracker[key].extend(values)
            rows.extend([members[j] * n_paths + column for j in keep])
            if keep:
                kept.append((len(rows), tuple(varied)))
        return QuickRuns(
            path=path_name, template=self, rows=rows, tracker=tracker, groups=tuple(kept)
        )

    def texts(self, columns: Mapping[str, list[Any]], varied: Sequence[str]) -> list[str]:
        """The config text of each run: the resolved config with the run's tracker values,
        compact, key-sorted JSON. The fixed text between the varied values (the rest of
        the config before and after them included), joined with each run's values
        (``json.dumps`` writes a float as its ``repr``, an int as its ``str``)."""
        # The fixed text before each varied value, and after the last.
        segments = [self.head_text + "{"]
        fields: list[list[str]] = []
        for n, key in enumerate(sorted(columns)):
            entry = ("," if n else "") + config_text(key) + ":"
            if key in varied:
                segments[-1] += entry
                kind = self.kinds[key]
                values = columns[key]
                if kind is float:
                    fields.append(list(map(float.__repr__, values)))
                elif kind is int:
                    fields.append(list(map(int.__repr__, values)))
                else:
                    fields.append([config_text(v) for v in values])
                segments.append("")
            else:
                segments[-1] += entry + config_text(self.tracker[key])
        segments[-1] += "}" + self.tail
        if not fields:
            return segments * len(next(iter(columns.values()), []))
        interleaved: list[Any] = [itertools.repeat(segments[0])]
        for values, segment in zip(fields, segments[1:], strict=True):
            interleaved += [values, itertools.repeat(segment)]
        # The repeats are endless: the runs' values end the zip.
        return list(map("".join, zip(*interleaved, strict=False)))


def load_yaml(source: Path, kind: str = "study file") -> tuple[Any, str]:
    """The data and the text of the YAML file ``source``; a missing, unreadable or
    malformed file is a one-line error that names it (a ``kind``) and the line."""
    try:
        text = source.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise StudyError(f"{source}: {no_such_file(source, kind)}") from None
    except UnicodeDecodeError as exc:
        raise StudyError(f"{source}: not UTF-8 text ({exc.reason})") from None
    except OSError as exc:
        raise StudyError(f"{source}: cannot read: {exc.strerror}") from None
    try:
        # As a track config is read: duplicate keys, a document containing itself, ...
        data = parse_yaml_text(text, str(source))
    except ConfigError as exc:
        raise StudyError(str(exc)) from None
    return data, text


def load_study(source: str | Path) -> Study:
    """Read and validate a study file; raise :class:`StudyError` with a one-line message."""
    source = require_file_path("source", source)
    data, text = load_yaml(source)
    if data is None:
        raise StudyError(f"{source}: the study file is empty")
    if not isinstance(data, Mapping):
        raise StudyError(
            f"{source}: the top level must be a mapping, but got {type(data).__name__}"
        )
    return study_from_dict(data, source=source, text=text)


#: The key of a waypoint path's CSV file, relative to the file that names it.
_FILE_KEY = "path.file"


def _file_resolved(value: Value, folder: Path) -> Value:
    """A relative waypoints file a study varies, made absolute against the study's folder,
    as the base config's own file is against the base's."""
    if isinstance(value, str) and value and not Path(value).is_absolute():
        return str((folder / value).resolve())
    return value


def _files_resolved(parameter: Parameter, folder: Path) -> Parameter:
    if parameter.name != _FILE_KEY or not isinstance(parameter, Categorical):
        return parameter
    values = tuple(_file_resolved(v, folder) for v in parameter.values)
    return dataclasses.replace(parameter, values=values)


def study_from_dict(
    data: Mapping[str, Any], *, source: Path | None = None, text: str | None = None
) -> Study:
    """A study from its mapping form; relative files resolve against ``source``'s folder."""
    if not isinstance(data, Mapping):
        raise StudyError(f"the study must be a mapping of its keys, but got {data!r}")
    unknown = unknown_keys(data, _TOP_KEYS)
    if "base" not in data and {"mechanism", "tracker"} & set(unknown):
        raise StudyError(
            f"{'' if source is None else f'{source}: '}this is a track config, not a study "
            "file: a study names one as its `base` "
            "(run a track config with `curvtrack track`, tune it with `curvtrack autotune`)"
        )
    if unknown:
        raise StudyError(f"unknown key {unknown[0]!r}; valid keys: {', '.join(_TOP_KEYS)}")
    folder = source.parent if source is not None else Path.cwd()
    name = data.get("name", source.stem if source is not None else "study")
    if not isinstance(name, str):
        raise StudyError(f"name: must be a string, but got {name!r}")
    problem = plain_name_problem(name)  # it names the study's folder, runs/<name>
    if problem is not None:
        raise StudyError(f"name: {problem}")
    if "base" not in data:
        raise StudyError("base: a study needs a base track config, but got none")
    base_file = data["base"]
    if not isinstance(base_file, str) or not base_file.strip():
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

    raw_params = data.get("parameters")
    if raw_params is None:  # absent, or the key alone
        raw_params = {}
    if not isinstance(raw_params, Mapping):
        raise StudyError(f"parameters: must be a mapping of dotted keys, but got {raw_params!r}")
    parameters = tuple(
        _files_resolved(parse_parameter(str(k), v), folder) for k, v in raw_params.items()
    )
    check_varied_keys([p.name for p in parameters], "parameters.")
    design = parse_design(data.get("design", {"type": "grid"}))
    if isinstance(design, ListDesign):
        runs = tuple(
            {k: _file_resolved(v, folder) if k == _FILE_KEY else v for k, v in run.items()}
            for run in design.runs
        )
        design = ListDesign(runs=runs)
    if isinstance(design, ListDesign) and parameters and data.get("tune") is None:
        # A tuning searches the parameters whatever the design; a sweep of a list design
        # would leave them out without a word.
        raise StudyError(
            f"parameters: a list design runs the settings it lists only, so "
            f"{', '.join(p.name for p in parameters)} would not vary; list them in "
            "design.runs, or use another design"
        )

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
        # A study given as a mapping: the hash of its canonical JSON (PyYAML's writer
        # would take longer than a small sweep's expansion).
        text_hash=hashlib.sha256(
            (text or json.dumps(data, sort_keys=True, default=str)).encode()
        ).hexdigest(),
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


def _key_place(study: Study, name: str) -> str:
    """Where the study file gives the varied key ``name``: its ``parameters``, or the first
    run of a list design that sets it."""
    if any(p.name == name for p in study.parameters):
        return f"parameters.{name}"
    first = next(k for k, point in enumerate(study.points()) if name in point)
    return f"design.runs[{first}].{name}"


def _given_values(study: Study) -> Iterator[tuple[str, str, Value, bool]]:
    """Every value the study file gives a varied key: where it gives it, the key, the
    value, and whether it is a range's end (``low``, ``high``) rather than a listed value
    (a parameter's list, a list design's run)."""
    for p in study.parameters:
        if isinstance(p, Categorical):
            for j, value in enumerate(p.values):
                yield f"parameters.{p.name}[{j}]", p.name, value, False
        else:
            kind = int if p.integer else float  # an integer range's runs take ints
            yield f"parameters.{p.name}.low", p.name, kind(p.low), True
            yield f"parameters.{p.name}.high", p.name, kind(p.high), True
    if isinstance(study.design, ListDesign):
        for k, run in enumerate(study.design.runs):
            for name, value in run.items():
                yield f"design.runs[{k}].{name}", name, value, False


def _check_values(study: Study) -> None:
    """A value that no run can take is bad input, not a failed run: every run given it
    would fail alike (and a list of a number and a name makes its column text). A tracker
    setting's value is checked alone (its type and its own bounds, a range's ends
    included); another key's listed values are tried on the base config, one of each type,
    for a value of the wrong type."""
    from curvtrack.config import TRACKER_KEYS
    from curvtrack.settings import setting_problem

    checked: set[tuple[str, type, Value]] = set()
    probes: dict[tuple[str, type], tuple[str, Value]] = {}
    for where, name, value, range_end in _given_values(study):
        field = name[len(_TRACKER_PREFIX) :]
        if name.startswith(_TRACKER_PREFIX) and field in TRACKER_KEYS:
            if (name, type(value), value) in checked:
                continue
            checked.add((name, type(value), value))
            problem = setting_problem(field, value)
            if problem is not None:
                raise StudyError(f"{where}: {problem}")
        elif not range_end:  # a range of another key is probed in ``_check_keys``
            probes.setdefault((name, type(value)), (where, value))
    for (name, _), (where, value) in probes.items():
        problem = _wrong_type(study, name, value)
        if problem is not None:
            raise StudyError(f"{where}: {problem}")


def _wrong_type(study: Study, name: str, value: Value) -> str | None:
    """The problem of ``value`` when it is of the wrong type for ``name``, a key that only
    the config's validation knows (a mechanism's or a path's): tried on the base config
    with the study's first path, as a run would be. None otherwise (its other faults are
    each run's, or another check's)."""
    raw = study.config_for({name: value}, study.paths[0][1])
    try:
        config_from_dict(raw, origin=study.name)
    except ConfigError as exc:
        if exc.wrong_type and exc.key == name:
            return exc.problem
    return None


def _check_keys(study: Study) -> None:
    """Every varied key must exist in a track config: probe it on the base config with
    each path (a key of the tracker section is known without; a path's key, such as a
    circle's radius, may be another path's unknown key)."""
    import dataclasses

    from curvtrack.config import TRACKER_KEYS
    from curvtrack.settings import TrackerSettings, choices_of

    fields = dataclasses.fields(TrackerSettings)
    whole = {f"{_TRACKER_PREFIX}{f.name}" for f in fields if f.type in (int, "int")}
    for p in study.parameters:
        if isinstance(p, Range) and p.name in whole and not p.integer:
            # Its every run would fail: a float where a whole number belongs.
            raise StudyError(
                f"parameters.{p.name}: {p.name[len(_TRACKER_PREFIX) :]} takes whole numbers; "
                "give the range `int: true`"
            )
    for p in study.parameters:
        if not isinstance(p, Range):
            continue
        # A number where the key takes a name (or a list): every run would fail.
        field = p.name[len(_TRACKER_PREFIX) :]
        if p.name.startswith(_TRACKER_PREFIX) and field in TRACKER_KEYS:
            choices = choices_of(field)  # the others are numbers (whole ones checked above)
            if choices is not None:
                raise StudyError(
                    f"parameters.{p.name}: a range gives numbers, but {field} takes one of "
                    f"{', '.join(choices)}; give a list of the values"
                )
        else:
            # Known only to the config's validation: a value of the range tried.
            problem = _wrong_type(study, p.name, p.from_unit(0.0))
            if problem is not None:
                raise StudyError(
                    f"parameters.{p.name}: a range gives numbers, but {problem}; give a list "
                    "of the values"
                )
    _check_values(study)
    for name in study.parameter_names:
        if name.startswith(_TRACKER_PREFIX) and name[len(_TRACKER_PREFIX) :] in TRACKER_KEYS:
            continue
        for path_name, path in study.paths:
            raw = study.config_for({name: _probe(study, name)}, path)
            try:
                config_from_dict(raw, origin=study.name)
            except ConfigError as exc:
                message = str(exc)
                if "unknown key" in message or "not a valid" in message:
                    on = f" (on path {path_name!r})" if len(study.paths) > 1 else ""
                    raise StudyError(f"{_key_place(study, name)}{on}: {message}") from None
