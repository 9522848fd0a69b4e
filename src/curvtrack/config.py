"""Track configs: the YAML schema, its loader, and the builder of a tracking run.

A track config names a mechanism with its initial pose, a desired path and the tracker
settings::

    name: paper_table1            # optional in a file, default: the file's stem
    mechanism: {type: rr, l1: 500.0, l2: 500.0, lambda0_deg: -10.0, mu0_deg: 20.0}
    path: {type: polynomial, coefficients: [946.4, -1.0e-3, 1.0e-5, -1.0e-6],
           x_start: 984.807753012208, x_end: -300.0}
    tracker: {position_error_limit: 10.0}      # every key optional: TrackerSettings defaults

Lengths are in mm and user-facing angles in degrees (keys ending in ``_deg``).

Validation is strict: unknown keys, strings or bools where numbers belong, NaN and
infinities are errors. Range checks are not repeated here: the constructors
(:class:`~curvtrack.settings.TrackerSettings`, :class:`~curvtrack.mechanisms.RRArm`, the
path classes) are their single source, and a loaded config has passed them. What needs the
mechanism and the path together (the path's start inside the reach, the initial pose near
the path) is checked by :func:`build_run`.

Every problem is raised as :class:`ConfigError`, whose message is one line naming the
dotted key (or the file) and the offending value.

YAML is read with two departures from PyYAML's YAML 1.1 defaults: numbers in exponent form
without a dot (``1e-3``) are floats, as in YAML 1.2, rather than strings; and a key given
twice in one mapping is an error rather than silently the last value.
"""

from __future__ import annotations

import copy
import dataclasses
import enum
import functools
import importlib
import json
import math
import os
import re
import typing
from collections.abc import Hashable, Iterable, Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictInt,
    ValidationError,
    ValidationInfo,
    create_model,
    field_validator,
    model_validator,
)

from curvtrack._numbers import beyond
from curvtrack.mechanisms.rr import RRArm, UnreachableError
from curvtrack.settings import TrackerSettings
from curvtrack.tracker import InitialPoseError, SingularPoseError, track

if TYPE_CHECKING:
    from curvtrack.mechanisms.base import Mechanism
    from curvtrack.paths.base import DesiredPath
    from curvtrack.results import TrackResult

__all__ = [
    "PATH_TYPES",
    "TRACKER_KEYS",
    "CirclePathConfig",
    "ConfigError",
    "LinePathConfig",
    "PathConfig",
    "PolynomialPathConfig",
    "RRMechanismConfig",
    "RunSetup",
    "TrackConfig",
    "WaypointsPathConfig",
    "apply_overrides",
    "build_path",
    "build_run",
    "check_reach",
    "config_from_dict",
    "config_text",
    "dotted_key_problem",
    "load_path_config",
    "load_track_config",
    "no_such_file",
    "packaged_config",
    "parse_overrides",
    "parse_yaml_text",
    "path_config_from_dict",
    "plain_name_problem",
    "require_file_path",
    "run_track",
]


# -- errors -------------------------------------------------------------------------------


class ConfigError(ValueError):
    """A problem with a config: ``str()`` is one line, ``"<key>: <problem>"``.

    ``key`` is the dotted key (``tracker.position_error_limit``), or the file (or
    ``<dict>``) for problems with the whole document. ``origin`` is the file or ``<dict>``
    the config came from, when known, for callers that juggle many configs.
    """

    def __init__(self, key: str, problem: str, *, origin: str | None = None) -> None:
        self.key = key
        self.problem = " ".join(problem.split())
        self.origin = origin
        #: The value at ``key`` is of the wrong type (a number for a name, a text for a
        #: number), whatever the rest of the config: set from the validation's error.
        self.wrong_type = False
        super().__init__(f"{key}: {self.problem}")


class _KeyedError(ValueError):
    """Raised inside the models: a problem with ``subkey`` of the section being validated
    (``None``: the section as a whole). Turned into a :class:`ConfigError` with the full key."""

    def __init__(self, subkey: str | None, problem: str) -> None:
        self.subkey = subkey
        self.problem = problem
        super().__init__(problem)


def _show(value: object) -> str:
    """A value and its type for a message: ``'10' (str)``."""
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{text} ({type(value).__name__})"


def _clean(message: str) -> str:
    """A constructor's message for embedding after a key: one line, no final period."""
    return " ".join(message.split()).rstrip(".")


def _key_in_message(message: str, keys: Sequence[str]) -> str | None:
    """The key a constructor's ``ValueError`` names: its first backticked identifier, or
    the earliest key mentioned as a word."""
    match = re.search(r"`([A-Za-z_]\w*)", message)
    if match and match.group(1) in keys:
        return match.group(1)
    found = [(m.start(), key) for key in keys if (m := re.search(rf"\b{key}\b", message))]
    return min(found)[1] if found else None


def _constructor_error(exc: ValueError, keys: Sequence[str]) -> _KeyedError:
    return _KeyedError(_key_in_message(str(exc), keys), _clean(str(exc)))


# -- YAML -----------------------------------------------------------------------------------


class _YamlLoader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2's numbers and an error on duplicate keys."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Hashable, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            if not isinstance(key, Hashable):
                continue  # the base class reports unhashable keys
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None,
                    None,
                    f"duplicate key {key!r} (first given at line {seen[key]})",
                    key_node.start_mark,
                )
            seen[key] = key_node.start_mark.line + 1
        return yaml.constructor.SafeConstructor.construct_mapping(self, node, deep=deep)


#: YAML 1.2's decimal numbers, where PyYAML reads YAML 1.1's: there ``1e-3`` is text, and
#: ``010`` is 8 (octal), ``1:30`` is 90 (base 60), ``0b101`` is 5 and ``1_0`` is 10. A
#: config's number means what it says, or is text that its check refuses.
_INT_TAG, _FLOAT_TAG = "tag:yaml.org,2002:int", "tag:yaml.org,2002:float"
_INT = re.compile(r"^[-+]?[0-9]+$")
_EXPONENT = r"[eE][-+]?[0-9]+"
_FLOAT = re.compile(
    rf"^(?:[-+]?(?:[0-9]+\.[0-9]*(?:{_EXPONENT})?|\.[0-9]+(?:{_EXPONENT})?|[0-9]+{_EXPONENT})"
    r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"
)


def _read_yaml_12_numbers(loader: type[yaml.SafeLoader] | type[yaml.CSafeLoader]) -> None:
    """Make ``loader`` resolve and construct numbers as YAML 1.2 does (see :data:`_INT`)."""
    loader.yaml_implicit_resolvers = {
        first: [(tag, rx) for tag, rx in entries if tag not in (_INT_TAG, _FLOAT_TAG)]
        for first, entries in loader.yaml_implicit_resolvers.items()
    }
    loader.add_implicit_resolver(_INT_TAG, _INT, list("-+0123456789"))
    loader.add_implicit_resolver(_FLOAT_TAG, _FLOAT, list("-+0123456789."))
    # A leading zero is no octal prefix: ``010`` is ten.
    loader.add_constructor(_INT_TAG, _construct_decimal_int)


def _construct_decimal_int(loader: yaml.BaseLoader, node: yaml.Node) -> int:
    assert isinstance(node, yaml.ScalarNode)
    return int(loader.construct_scalar(node))


_read_yaml_12_numbers(_YamlLoader)

#: The same loader on libyaml's parser, where PyYAML has it: several times faster on the
#: documents it accepts. A document it rejects is parsed again by :class:`_YamlLoader`,
#: whose error messages the user sees whatever the installation.
_FastYamlLoader: type | None = None
if getattr(yaml, "__with_libyaml__", False):

    class _CYamlLoader(yaml.CSafeLoader):
        construct_mapping = _YamlLoader.construct_mapping

    _read_yaml_12_numbers(_CYamlLoader)
    _FastYamlLoader = _CYamlLoader


def _parse_yaml(text: str, where: str) -> object:
    """Parse one YAML document; errors are :class:`ConfigError` keyed by ``where``.

    A text parsed before in this process is not parsed again: a sweep, a tuning loop or a
    notebook reads the same base config many times, and parsing it costs several times
    more than copying its data (each caller gets its own copy, to change at will). A long
    text (a table of waypoints, say) is parsed each time rather than kept.
    """
    if len(text) > _KEPT_TEXT_CHARS:
        return parse_yaml_text(text, where)
    return _copy_plain(_parsed_yaml(text, where))


#: The longest YAML text whose parse is kept for the process (see :func:`_parse_yaml`).
_KEPT_TEXT_CHARS = 65536


def _copy_plain(data: object) -> object:
    """A copy of parsed YAML data: its mappings and sequences new, its scalars shared
    (they cannot change)."""
    if isinstance(data, dict):
        return {key: _copy_plain(value) for key, value in data.items()}
    if isinstance(data, list):
        return [_copy_plain(value) for value in data]
    if isinstance(data, tuple):  # an ordered map's pairs
        return tuple(_copy_plain(value) for value in data)
    if isinstance(data, set):
        return set(data)
    return data


@functools.lru_cache(maxsize=32)
def _parsed_yaml(text: str, where: str) -> object:
    """:func:`parse_yaml_text`, kept: callers must not change what it returns."""
    return parse_yaml_text(text, where)


def parse_yaml_text(text: str, where: str) -> object:
    """One YAML document as curvtrack reads every file: YAML 1.2 exponent floats, no
    duplicate keys, no document that contains itself or nests without end. Errors are
    one-line :class:`ConfigError` keyed by ``where`` (the file, or the option)."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as exc:
        # A command-line argument holds an undecodable byte as a lone surrogate.
        char = text[exc.start]
        byte = f"0x{ord(char) - 0xDC00:02x}" if 0xDC80 <= ord(char) <= 0xDCFF else repr(char)
        raise ConfigError(where, f"not UTF-8 text (it holds the byte {byte})") from None
    data = _parse_text(text, where)
    _check_tree(data, where)
    return data


#: Nesting deeper than this is no config: a document that deep is an error.
_MAX_NESTING = 100
#: Values a document may hold once its aliases are expanded (a study of 100,000 listed
#: runs holds some 600,000). Aliases of aliases multiply: ten lines of them can stand
#: for a billion values, which the copy and the validation would make one by one.
_MAX_VALUES = 1_000_000


def _check_tree(data: object, where: str) -> None:
    """Raise when ``data`` contains itself (an alias inside its own anchor, ``&x [*x]``)
    or nests deeper than :data:`_MAX_NESTING`: walking such data (validation, a copy, a
    config's text) would not end, or end in a RecursionError; or holds more than
    :data:`_MAX_VALUES` values with its aliases expanded. Shared parts are walked once, so
    a document of aliases of aliases costs no more than its nodes."""
    heights: dict[int, int] = {}
    sizes: dict[int, int] = {}  # values in a node, its aliases expanded, itself included
    ancestors: set[int] = set()
    stack: list[tuple[object, bool]] = [(data, False)]
    while stack:
        node, finished = stack.pop()
        if not isinstance(node, dict | list | tuple):
            continue
        children = list(node.values()) if isinstance(node, dict) else list(node)
        key = id(node)
        if finished:
            ancestors.discard(key)
            height = 1 + max((heights.get(id(c), 0) for c in children), default=0)
            if height > _MAX_NESTING:
                raise ConfigError(where, f"the document nests more than {_MAX_NESTING} levels deep")
            heights[key] = height
            size = 1 + sum(sizes.get(id(c), 1) for c in children)
            if size > _MAX_VALUES:
                raise ConfigError(
                    where,
                    f"the document holds more than {_MAX_VALUES:,} values once its aliases "
                    "are expanded",
                )
            sizes[key] = size
        elif key in ancestors:
            raise ConfigError(
                where, "an alias refers to its own anchor: the document contains itself"
            )
        elif key not in heights:
            ancestors.add(key)
            stack.append((node, True))
            stack.extend((child, False) for child in children)


def _parse_text(text: str, where: str) -> object:
    try:
        return _load_text(text, where)
    except RecursionError:
        raise ConfigError(
            where, f"malformed YAML: it nests more than {_MAX_NESTING} levels deep"
        ) from None


def _load_text(text: str, where: str) -> object:
    if _FastYamlLoader is not None:
        try:
            return yaml.load(text, Loader=_FastYamlLoader)  # a CSafeLoader subclass
        except yaml.YAMLError:
            pass  # the message comes from the pure-Python parser, below
    try:
        return yaml.load(text, Loader=_YamlLoader)  # a SafeLoader subclass
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        problem = exc.problem or "invalid YAML"
        if exc.context:
            problem = f"{problem} ({exc.context})"
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise ConfigError(where, f"malformed YAML{at}: {problem}", origin=where) from None
    except yaml.YAMLError as exc:
        raise ConfigError(where, f"malformed YAML: {exc}", origin=where) from None


def require_file_path(key: str, value: object) -> Path:
    """``value`` as a :class:`~pathlib.Path`; a ``TypeError`` naming ``key`` when it is no
    file's path (``Path(42)`` said only "expected str, bytes or os.PathLike object")."""
    if not isinstance(value, str | os.PathLike):
        raise TypeError(
            f"`{key}` must be a file's path (a str or a Path), but got {key}={value!r}."
        )
    return Path(value)


def no_such_file(path: Path, kind: str = "file") -> str:
    """What to say of a ``path`` that does not exist: a dangling link names its target."""
    if path.is_symlink():
        return f"no such {kind}: a symbolic link to {os.readlink(path)}, which does not exist"
    return f"no such {kind}"


def _read_yaml_file(source: str | Path) -> tuple[object, str, Path]:
    """The parsed document of a file, its name for messages, and its directory."""
    path = require_file_path("source", source)
    where = str(source)
    if not path.exists():
        raise ConfigError(where, no_such_file(path), origin=where)
    if not path.is_file():
        raise ConfigError(where, "not a file", origin=where)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(where, f"not UTF-8 text ({exc.reason})", origin=where) from None
    except OSError as exc:
        raise ConfigError(where, f"cannot read: {exc.strerror}", origin=where) from None
    data = _parse_yaml(text, where)
    if data is None:
        raise ConfigError(where, "empty config file", origin=where)
    return data, where, path.absolute().parent


# -- the schema -----------------------------------------------------------------------------


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)

    def resolved(self) -> dict[str, Any]:
        """The section as plain YAML-serialisable data: defaults filled in, enums as
        strings, file paths absolute, unset options left out. Validating it again gives an
        equal section."""
        data: dict[str, Any] = self.model_dump(mode="json", exclude_none=True)
        return data


def _point(value: object) -> object:
    """Accept a YAML list ``[x, y]`` for a point; the items are then checked strictly."""
    if isinstance(value, list | tuple) and len(value) == 2:
        return tuple(value)
    raise ValueError(f"expected a point [x, y] in mm, got {_show(value)}")


def _file_name(value: object) -> object:
    """A file's name, as text: an empty one is the config's own folder, and a number none."""
    if isinstance(value, Path) or value is None:
        return value
    if not isinstance(value, str):
        raise ValueError(f"expected a file name (text), got {_show(value)}")
    if not value.strip():
        raise ValueError(f"expected a file name, got {value!r}")
    return value


def _sequence(value: object) -> object:
    if isinstance(value, list | tuple):
        return tuple(value)
    raise ValueError(f"expected a list, got {_show(value)}")


def plain_name_problem(name: str) -> str | None:
    """Why ``name`` cannot name a run's own folder or file (``runs/<name>``,
    ``best_<name>.yaml``), or None: it would name another folder, or one outside."""
    if not name:
        return "must not be empty"
    if name in (".", "..") or any(c in name for c in "/\\\0"):
        return f"must be a plain name (no '/', no '\\', not '.' or '..'), but got {name!r}"
    if any(not c.isprintable() for c in name):
        # A newline or an escape in a folder's name garbles every listing that shows it.
        return f"must be printable (no control characters), but got {name!r}"
    if name != name.strip():
        return f"must not start or end with white space, but got {name!r}"
    size = len(name.encode("utf-8", "surrogatepass"))
    if size > MAX_NAME_BYTES:
        # The file system's limit is 255 bytes a name, with ``best_`` and ``.yaml`` to come.
        return (
            f"must be at most {MAX_NAME_BYTES} bytes long (it names folders and files), but "
            f"got {size} bytes, starting {name[:20]!r}"
        )
    return None


#: The longest name (bytes, UTF-8) of a run, a study or a path: it names folders and files.
MAX_NAME_BYTES = 200


def _plain_name(value: str) -> str:
    problem = plain_name_problem(value)
    if problem is not None:
        raise ValueError(problem)
    return value


_Name = Annotated[str, Field(min_length=1), AfterValidator(_plain_name)]
_Point = Annotated[tuple[float, float], BeforeValidator(_point)]


class RRMechanismConfig(_Section):
    """The RR arm (lengths in mm) and where it starts: the initial pose in degrees, or
    ``elbow`` to start at the path's start by inverse kinematics (``positive``: the elbow
    angle mu in (0, 180) degrees, ``negative``: in (-180, 0))."""

    type: Literal["rr"] = "rr"
    l1: float
    l2: float
    lambda0_deg: float | None = None
    mu0_deg: float | None = None
    elbow: Literal["positive", "negative"] | None = None

    @model_validator(mode="after")
    def _check(self) -> RRMechanismConfig:
        pose = {"lambda0_deg": self.lambda0_deg, "mu0_deg": self.mu0_deg}
        given = [key for key, value in pose.items() if value is not None]
        if self.elbow is not None and given:
            raise _KeyedError(
                None,
                f"give either the initial pose (lambda0_deg, mu0_deg) or elbow, not both "
                f"(got elbow={self.elbow!r} and {', '.join(given)})",
            )
        if self.elbow is None and len(given) == 0:
            raise _KeyedError(
                None, "give the initial pose (lambda0_deg and mu0_deg) or elbow; got neither"
            )
        if self.elbow is None and len(given) == 1:
            (missing,) = set(pose) - set(given)
            raise _KeyedError(missing, f"required with {given[0]} for the initial pose")
        self._build()
        return self

    def _build(self) -> RRArm:
        try:
            return RRArm(l1=self.l1, l2=self.l2)
        except ValueError as exc:
            raise _constructor_error(exc, ("l1", "l2")) from None


class _PathSection(_Section):
    """A path section. Its keys but ``type`` and ``name`` are the keyword arguments of the
    path class ``_factory`` in :mod:`curvtrack.paths`, whose constructor is the single
    source of the range checks; it runs once at load, so a loaded config is known to build.
    """

    _factory: ClassVar[str]
    if TYPE_CHECKING:
        name: str  # each path type declares it, with the type as its default

    @model_validator(mode="after")
    def _check(self) -> _PathSection:
        self._build()
        return self

    def _build(self) -> DesiredPath:
        keys = [key for key in type(self).model_fields if key not in ("type", "name")]
        return self._construct(keys, **{key: getattr(self, key) for key in keys})

    def _construct(self, keys: Sequence[str], **kwargs: Any) -> DesiredPath:
        factory = getattr(importlib.import_module("curvtrack.paths"), self._factory)
        try:
            path: DesiredPath = factory(**kwargs, name=self.name)
        except ValueError as exc:
            raise _constructor_error(exc, keys) from None
        return path


class PolynomialPathConfig(_PathSection):
    """``y = c0 + c1 x + c2 x^2 + ...`` (mm) travelled from ``x_start`` to ``x_end``."""

    _factory = "PolynomialPath"
    type: Literal["polynomial"] = "polynomial"
    name: _Name = "polynomial"
    coefficients: Annotated[tuple[float, ...], BeforeValidator(_sequence)]
    x_start: float
    x_end: float


class CirclePathConfig(_PathSection):
    """An arc about ``center`` (mm) from the angle ``start_deg`` about it; ``sweep_deg`` > 0
    counter-clockwise, < 0 clockwise, +-360 a closed loop."""

    _factory = "CirclePath"
    type: Literal["circle"] = "circle"
    name: _Name = "circle"
    center: _Point
    radius: float
    start_deg: float
    sweep_deg: float


class LinePathConfig(_PathSection):
    """The segment from ``start`` to ``end`` (mm)."""

    _factory = "LinePath"
    type: Literal["line"] = "line"
    name: _Name = "line"
    start: _Point
    end: _Point


class WaypointsPathConfig(_PathSection):
    """The spline through ``points`` (mm), or through the ``x, y`` rows of a CSV ``file``.

    A relative ``file`` is resolved against the config file's directory at load time and
    kept absolute.
    """

    _factory = "WaypointsPath"
    type: Literal["waypoints"] = "waypoints"
    name: _Name = "waypoints"
    points: Annotated[tuple[_Point, ...], BeforeValidator(_sequence)] | None = None
    file: Annotated[Path, Field(strict=False), BeforeValidator(_file_name)] | None = None

    @field_validator("file")
    @classmethod
    def _resolve_file(cls, value: Path | None, info: ValidationInfo) -> Path | None:
        if value is None or value.is_absolute():
            return value
        source_dir = (info.context or {}).get("source_dir")
        if source_dir is None:
            raise ValueError(
                f"relative path {str(value)!r} but no config directory to resolve it "
                "against; give an absolute path (or source_dir= to config_from_dict)"
            )
        return (Path(source_dir) / value).resolve()

    def _build(self) -> DesiredPath:
        from curvtrack.paths import read_waypoints_csv

        if (self.points is None) == (self.file is None):
            got = "both" if self.points is not None else "neither"
            raise _KeyedError(None, f"give exactly one of 'points' or 'file'; got {got}")
        if self.points is not None:
            return self._construct(["points"], points=self.points)
        assert self.file is not None
        try:
            points = read_waypoints_csv(self.file)
        except (OSError, ValueError) as exc:
            raise _KeyedError("file", _clean(str(exc))) from None
        try:
            return self._construct(["points"], points=points)
        except _KeyedError as exc:
            raise _KeyedError("file", f"{str(self.file)!r}: {exc.problem}") from None


#: A path section, told apart by its ``type``.
PathConfig = Annotated[
    PolynomialPathConfig | CirclePathConfig | LinePathConfig | WaypointsPathConfig,
    Field(discriminator="type"),
]

_PATH_MODELS: dict[str, type[_PathSection]] = {
    "polynomial": PolynomialPathConfig,
    "circle": CirclePathConfig,
    "line": LinePathConfig,
    "waypoints": WaypointsPathConfig,
}

#: The path types of the ``path.type`` tag.
PATH_TYPES: tuple[str, ...] = tuple(_PATH_MODELS)


def _tracker_model() -> type[BaseModel]:
    """The strict schema of the tracker section, generated from TrackerSettings' fields so
    that the two cannot drift: floats finite, ints not bools, enums by their values."""
    hints = typing.get_type_hints(TrackerSettings)
    specs: dict[str, Any] = {}
    for f in dataclasses.fields(TrackerSettings):
        kind = hints[f.name]
        annotation: Any
        if kind is float:
            annotation = float
        elif kind is int:
            annotation = StrictInt
        elif isinstance(kind, type) and issubclass(kind, enum.StrEnum):
            annotation = Annotated[kind, Field(strict=False)]
        else:
            raise TypeError(f"no config type for TrackerSettings.{f.name}: {kind!r}")
        specs[f.name] = (annotation, f.default)
    return create_model("tracker", __config__=_Section.model_config, **specs)


_TRACKER_MODEL = _tracker_model()

#: The keys of the tracker section: the fields of TrackerSettings.
TRACKER_KEYS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(TrackerSettings))


def _tracker_settings(value: object) -> object:
    """The tracker section as TrackerSettings; a missing or null section is all defaults."""
    if isinstance(value, TrackerSettings):
        return value
    if value is None:
        value = {}
    if not isinstance(value, Mapping):
        raise _KeyedError(None, f"expected a mapping of tracker settings, got {_show(value)}")
    section = _TRACKER_MODEL.model_validate(dict(value))
    try:
        return TrackerSettings(**{key: getattr(section, key) for key in TRACKER_KEYS})
    except ValueError as exc:
        raise _constructor_error(exc, TRACKER_KEYS) from None


class TrackConfig(_Section):
    """A whole track config: ``name``, ``mechanism``, ``path`` and ``tracker``.

    :meth:`resolved` gives every tracker setting, so ``config_from_dict(c.resolved()) == c``
    and its YAML dump (:meth:`to_yaml`) loads to an equal config from any directory.
    """

    name: _Name
    mechanism: RRMechanismConfig
    path: PathConfig
    tracker: Annotated[TrackerSettings, BeforeValidator(_tracker_settings)] = Field(
        default_factory=TrackerSettings
    )

    def to_yaml(self) -> str:
        """:meth:`resolved` as a YAML document, keys in schema order."""
        return yaml.safe_dump(self.resolved(), sort_keys=False)

    def with_path(self, path: PathConfig) -> TrackConfig:
        """The same run on another path (validated again as a whole)."""
        data = self.resolved()
        data["path"] = path.resolved()
        return config_from_dict(data)


class _PathFile(_Section):
    """A path-only config, validated as the ``path`` section of a wrapper."""

    path: PathConfig


# -- pydantic errors as one line ----------------------------------------------------------

_NOUNS = {
    "float_type": "a number",
    "int_type": "an integer",
    "string_type": "a string",
    "finite_number": "a finite number",
    "string_too_short": "a non-empty string",
}


def _section_keys(loc: tuple[object, ...]) -> list[str]:
    """The valid keys of the section at the raw pydantic location ``loc``."""
    if loc == ():
        return list(TrackConfig.model_fields)
    if loc == ("mechanism",):
        return list(RRMechanismConfig.model_fields)
    if loc == ("tracker",):
        return list(TRACKER_KEYS)
    if len(loc) == 2 and loc[0] == "path" and loc[1] in _PATH_MODELS:
        return list(_PATH_MODELS[str(loc[1])].model_fields)
    return []


#: Pydantic's errors of a value of the wrong type, not of a value out of its range.
_WRONG_TYPE = frozenset(
    {"float_type", "int_type", "string_type", "bool_type", "literal_error", "enum", "list_type"}
)


def _from_validation_error(
    exc: ValidationError, origin: str, *, path_only: bool = False
) -> ConfigError:
    error = _error_of(exc, origin, path_only=path_only)
    error.wrong_type = exc.errors()[0]["type"] in _WRONG_TYPE
    return error


def _error_of(exc: ValidationError, origin: str, *, path_only: bool) -> ConfigError:
    err = exc.errors()[0]
    raw = tuple(err["loc"])
    kind = err["type"]
    value = err.get("input")
    # Drop the union tag pydantic puts after "path": the user never writes it.
    loc = raw[:1] + raw[2:] if raw[:1] == ("path",) and raw[1:2] and raw[1] in PATH_TYPES else raw
    parts = [str(p) for p in loc]
    if path_only:
        parts = parts[1:]

    def key(extra: list[str]) -> str:
        return ".".join(parts + extra) or origin

    types = ", ".join(PATH_TYPES)
    if kind == "extra_forbidden":
        parent, name = ".".join(parts[:-1]) or origin, parts[-1]
        valid = ", ".join(sorted(_section_keys(raw[:-1])))
        return ConfigError(parent, f"unknown key {name!r}; valid keys: {valid}", origin=origin)
    if kind == "union_tag_invalid":
        tag = value.get("type") if isinstance(value, Mapping) else err.get("ctx", {}).get("tag")
        return ConfigError(
            key(["type"]),
            f"unknown path type {_show(tag)}; valid path types: {types}",
            origin=origin,
        )
    if kind == "union_tag_not_found":
        return ConfigError(
            key(["type"]), f"required key missing; valid path types: {types}", origin=origin
        )
    if kind == "missing":
        return ConfigError(key([]), "required key missing", origin=origin)
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        return ConfigError(key([]), f"expected a mapping, got {_show(value)}", origin=origin)
    if kind == "value_error":
        cause = err.get("ctx", {}).get("error")
        if isinstance(cause, _KeyedError):
            extra = [cause.subkey] if cause.subkey else []
            return ConfigError(key(extra), cause.problem, origin=origin)
        problem = str(cause) if cause is not None else err["msg"]
        return ConfigError(key([]), _clean(problem), origin=origin)
    if kind in _NOUNS:
        return ConfigError(key([]), f"expected {_NOUNS[kind]}, got {_show(value)}", origin=origin)
    message = str(err["msg"]).replace("Input should be", "expected")
    return ConfigError(key([]), f"{message}, got {_show(value)}", origin=origin)


# -- overrides ------------------------------------------------------------------------------


def _split_key(dotted: str, where: str) -> list[str]:
    """``dotted``'s parts; ``where`` names it in the error (``--set key``, or the key of a
    study's parameter)."""
    problem = dotted_key_problem(dotted)
    if problem is not None:
        raise ConfigError(where, problem)
    return dotted.split(".")


def dotted_key_problem(dotted: str) -> str | None:
    """Why ``dotted`` is not a ``dotted.key`` (of ``--set``, of a study's parameter), or
    None."""
    if not dotted or any(not p.strip() or p != p.strip() for p in dotted.split(".")):
        return "malformed key: expected dotted.key with non-empty parts"
    return None


def overlapping_keys(keys: Iterable[str]) -> tuple[str, str] | None:
    """Two of the dotted ``keys`` of which the second lies inside the first (``tracker``
    and ``tracker.max_steps``), or None: the one set later would replace the other, and
    which that is would depend on their order."""
    given = list(keys)
    for outer in given:
        for inner in given:
            if inner.startswith(outer + "."):
                return outer, inner
    return None


def parse_overrides(overrides: Sequence[str]) -> dict[str, object]:
    """``--set``-style ``dotted.key=value`` strings as a mapping; each value is parsed as
    YAML (``3`` a number, ``desired`` a string, ``[0, 1]`` a list, ``null`` None)."""
    if isinstance(overrides, str):
        raise TypeError("`overrides` must be a sequence of 'key=value' strings, not one string")
    parsed: dict[str, object] = {}
    for text in overrides:
        dotted, sep, raw = text.partition("=")
        dotted = dotted.strip()
        if not sep or not dotted:
            raise ConfigError("--set", f"expected dotted.key=value, got {text!r}")
        _split_key(dotted, f"--set {dotted}")
        if dotted in parsed:
            raise ConfigError(f"--set {dotted}", "given more than once")
        parsed[dotted] = _parse_yaml(raw, f"--set {dotted}") if raw.strip() else None
    overlap = overlapping_keys(parsed)
    if overlap is not None:
        outer, inner = overlap
        raise ConfigError(
            f"--set {inner}", f"lies inside --set {outer}, and one would replace the other"
        )
    return parsed


def config_text(resolved: Any) -> str:
    """The canonical JSON of a resolved config, or of a part of one (sorted keys, no
    spaces): what a sweep's table keeps of each run and what its ``run_id`` hashes."""
    return json.dumps(resolved, sort_keys=True, separators=(",", ":"), allow_nan=True)


def apply_overrides(data: Mapping[str, Any], overrides: Mapping[str, object]) -> dict[str, Any]:
    """A copy of ``data`` with each dotted key set to its value (missing sections are
    created; an integer part indexes a list). ``data`` itself is not changed.

    Whether a key exists in the schema is checked when the result is validated, so an
    unknown key is reported there with the valid keys of its section.
    """
    result: dict[str, Any] = copy.deepcopy(dict(data))
    for dotted, value in overrides.items():
        if not isinstance(dotted, str):
            raise TypeError(f"an override's key must be a dotted string, but got {dotted!r}")
        parts = _split_key(dotted, dotted)
        node: Any = result
        for depth, part in enumerate(parts):
            last = depth == len(parts) - 1
            if isinstance(node, dict):
                if last:
                    node[part] = copy.deepcopy(value)
                    break
                child = node.get(part)
                if child is None:
                    child = node[part] = {}
                elif isinstance(child, Mapping) and not isinstance(child, dict):
                    child = node[part] = dict(child)
            elif isinstance(node, list):
                if not (part.isdigit() and int(part) < len(node)):
                    parent = ".".join(parts[:depth])
                    raise ConfigError(
                        dotted, f"no item {part!r} in {parent}, a list of {len(node)} items"
                    )
                if last:
                    node[int(part)] = copy.deepcopy(value)
                    break
                child = node[int(part)]
            else:
                parent = ".".join(parts[:depth])
                raise ConfigError(
                    dotted, f"cannot set: {parent} is {_show(node)}, not a mapping or list"
                )
            node = child
    return result


# -- loading --------------------------------------------------------------------------------


_TRACK_SECTIONS = "sections (name, mechanism, path, tracker)"
_PATH_KEYS = "path keys (type, ...)"


def _require_mapping(data: object, where: str, what: str) -> Mapping[str, Any]:
    if not isinstance(data, Mapping):
        raise ConfigError(
            where, f"the top level must be a mapping of {what}, got {_show(data)}", origin=where
        )
    return data


def config_from_dict(
    data: Mapping[str, Any], *, source_dir: Path | None = None, origin: str = "<dict>"
) -> TrackConfig:
    """Validate a track config given as plain data (``name`` is required here).

    ``source_dir`` resolves a relative ``path.file``; ``origin`` names the data in messages
    about the whole document.
    """
    _require_mapping(data, origin, _TRACK_SECTIONS)
    try:
        return TrackConfig.model_validate(data, context={"source_dir": source_dir})
    except ValidationError as exc:
        raise _from_validation_error(exc, origin) from None


def _read_config_file(
    source: str | Path, overrides: Sequence[str], what: str
) -> tuple[dict[str, Any], str, Path]:
    """A config file's mapping with the overrides applied and ``name`` defaulting to the
    file's stem; its name for messages; its directory."""
    parsed = parse_overrides(overrides)
    data, where, source_dir = _read_yaml_file(source)
    resolved = apply_overrides(_require_mapping(data, where, what), parsed)
    resolved.setdefault("name", Path(source).stem)
    return resolved, where, source_dir


def load_track_config(source: str | Path, overrides: Sequence[str] = ()) -> TrackConfig:
    """Read a track config file, apply ``--set``-style ``dotted.key=value`` overrides and
    validate it. A missing ``name`` is the file's stem."""
    data, where, source_dir = _read_config_file(source, overrides, _TRACK_SECTIONS)
    return config_from_dict(data, source_dir=source_dir, origin=where)


def path_config_from_dict(
    data: Mapping[str, Any], *, source_dir: Path | None = None, origin: str = "<dict>"
) -> PathConfig:
    """Validate a path section given as plain data (a missing ``name`` is the type)."""
    _require_mapping(data, origin, _PATH_KEYS)
    try:
        wrapper = _PathFile.model_validate({"path": data}, context={"source_dir": source_dir})
    except ValidationError as exc:
        raise _from_validation_error(exc, origin, path_only=True) from None
    return wrapper.path


def load_path_config(source: str | Path, overrides: Sequence[str] = ()) -> PathConfig:
    """Read a path-only config file: a path section at the top level (``type: circle``,
    ...). A missing ``name`` is the file's stem, so that the paths of a study differ."""
    data, where, source_dir = _read_config_file(source, overrides, _PATH_KEYS)
    if "type" not in data and isinstance(data.get("path"), Mapping):
        # It said "type: required key missing", of a file that has one, in its path section.
        raise ConfigError(
            where,
            "this is a track config (a `path` section among others); a path file holds a "
            "path section's keys at its top level (type, ...)",
            origin=where,
        )
    return path_config_from_dict(data, source_dir=source_dir, origin=where)


def packaged_config(name: str) -> Path:
    """The file of a track config shipped with the package, by its stem
    (``paper_table1``, ``paper_curvature_0009``, ``paper_position_3mm``)."""
    data = resources.files("curvtrack") / "data"
    names = sorted(p.name.removesuffix(".yaml") for p in data.iterdir() if p.name.endswith(".yaml"))
    if name not in names:
        raise ConfigError(name, f"no packaged config of that name; valid names: {', '.join(names)}")
    return Path(str(data / f"{name}.yaml"))


# -- building a run -------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, kw_only=True, slots=True)
class RunSetup:
    """Everything :func:`~curvtrack.tracker.track` takes; ``lam0``, ``mu0`` in radians."""

    mechanism: Mechanism
    path: DesiredPath
    settings: TrackerSettings
    lam0: float
    mu0: float


def _keyed(section: str, exc: _KeyedError) -> ConfigError:
    return ConfigError(f"{section}.{exc.subkey}" if exc.subkey else section, exc.problem)


def build_path(config: PathConfig) -> DesiredPath:
    """The path object of a path section; errors are keyed ``path.<key>``.

    Equal sections share one object: a path is immutable but for its lazily built
    arc-length table, and a study runs thousands of settings on the same few paths.
    """
    try:
        return _shared_path(config, file_stamp(getattr(config, "file", None)))
    except _KeyedError as exc:
        raise _keyed("path", exc) from None


@functools.lru_cache(maxsize=64)
def _shared_path(config: PathConfig, stamp: str) -> DesiredPath:
    """The path of ``config``, shared while ``stamp`` (the file it reads, if any, as
    :func:`file_stamp` gives it) is the same: a file changed on disk is read again."""
    return config._build()


def file_stamp(file: str | Path | None) -> str:
    """The size and time of change of ``file``, as text ("" for no file): a path built
    from a file is kept only as long as these stay the same."""
    if not file:
        return ""
    try:
        info = os.stat(file)
    except OSError:
        return "missing"
    return f"{info.st_size}:{info.st_mtime_ns}"


def check_reach(config: TrackConfig) -> None:
    """The checks of :func:`build_run` that its mechanism and path alone decide: the path
    starts inside the arm's reach, and on the named elbow branch when there is one. A study
    that varies tracker values only fails all its runs when these fail."""
    _placement(config)


@dataclasses.dataclass(frozen=True, kw_only=True, slots=True)
class _Placement:
    """A config's arm and path with the initial pose (rad) they give, and the words that
    :func:`build_run`'s messages need: the key the pose comes from, the pose and the
    reach."""

    arm: RRArm
    path: DesiredPath
    lam0: float
    mu0: float
    pose_key: str
    pose: str
    reach: str


def _placement(config: TrackConfig) -> _Placement:
    """The checks of :func:`check_reach`, and what passes them."""
    mc = config.mechanism
    try:
        arm = mc._build()
    except _KeyedError as exc:
        raise _keyed("mechanism", exc) from None
    path = build_path(config.path)
    reach = f"[{arm.r_min:.6g}, {arm.r_max:.6g}] mm from the base"

    sx, sy = path.start
    if arm.reach_margin(sx, sy) < 0.0:
        raise ConfigError(
            "path",
            f"the path starts at ({sx:.6g}, {sy:.6g}) mm, {math.hypot(sx, sy):.6g} mm from "
            f"the base, outside the arm's reach {reach}",
        )
    if mc.elbow is not None:
        try:
            lam0, mu0 = arm.inverse(sx, sy, 1 if mc.elbow == "positive" else -1)
        except UnreachableError as exc:
            raise ConfigError("mechanism.elbow", _clean(str(exc))) from None
        pose_key = "path"
        pose = f"the path's start ({sx:.6g}, {sy:.6g}) mm"
    else:
        assert mc.lambda0_deg is not None
        assert mc.mu0_deg is not None
        # Reduced to within a turn exactly (``fmod`` does not round), as a circle's start
        # is: at 1e308 degrees the sum of the two angles lost mu0 to rounding.
        lam0 = math.radians(math.fmod(mc.lambda0_deg, 360.0))
        mu0 = math.radians(math.fmod(mc.mu0_deg, 360.0))
        pose_key = "mechanism"
        pose = f"the initial pose lambda0_deg={mc.lambda0_deg!r}, mu0_deg={mc.mu0_deg!r}"
    return _Placement(
        arm=arm, path=path, lam0=lam0, mu0=mu0, pose_key=pose_key, pose=pose, reach=reach
    )


def build_run(config: TrackConfig) -> RunSetup:
    """The mechanism, path, settings and initial pose of a config, checked together: the
    path must start inside the arm's reach and the initial pose put C within the position
    error limit of the path."""
    placed = _placement(config)
    arm, path, settings = placed.arm, placed.path, config.tracker
    cx, cy = arm.position(placed.lam0, placed.mu0)
    margin = arm.reach_margin(cx, cy)
    if margin <= settings.boundary_margin:
        raise ConfigError(
            placed.pose_key,
            f"{placed.pose} puts C at ({cx:.6g}, {cy:.6g}) mm, {margin:.3g} mm from the edge "
            f"of the reach {placed.reach}, within "
            f"tracker.boundary_margin={settings.boundary_margin!r} mm: the run would end at once",
        )
    ex, ey = path.point(path.closest(cx, cy))
    err = math.hypot(cx - ex, cy - ey)
    if err > settings.position_error_limit:
        raise ConfigError(
            placed.pose_key,
            f"{placed.pose} puts C at ({cx:.6g}, {cy:.6g}) mm, "
            f"{beyond(err, settings.position_error_limit)} mm from the path, more "
            f"than tracker.position_error_limit={settings.position_error_limit!r} mm",
        )
    return RunSetup(mechanism=arm, path=path, settings=settings, lam0=placed.lam0, mu0=placed.mu0)


#: What a run of a config may raise for the config's own faults (its message says what is
#: wrong); anything else is a bug.
RUN_ERRORS: tuple[type[Exception], ...] = (
    ConfigError,
    InitialPoseError,
    SingularPoseError,
    UnreachableError,
)


def run_track(config: TrackConfig) -> TrackResult:
    """Build and run one tracking run; setup problems are :class:`ConfigError`."""
    if not isinstance(config, TrackConfig):
        raise TypeError(
            f"`config` must be a TrackConfig (see config_from_dict), but got {config!r}"
        )
    setup = build_run(config)
    try:
        return track(setup.mechanism, setup.path, setup.settings, setup.lam0, setup.mu0)
    except InitialPoseError as exc:
        key = "path" if config.mechanism.elbow is not None else "mechanism"
        raise ConfigError(key, f"lambda0_deg/mu0_deg: {_clean(str(exc))}") from exc
