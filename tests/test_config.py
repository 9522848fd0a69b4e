"""The YAML config schema, loader and builder: every bad input is a one-line ConfigError
naming the key, the shipped configs are the paper's, and configs round-trip."""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import re
from pathlib import Path
from typing import Any

import pytest
import yaml

from curvtrack.config import (
    PATH_TYPES,
    TRACKER_KEYS,
    CirclePathConfig,
    ConfigError,
    LinePathConfig,
    TrackConfig,
    WaypointsPathConfig,
    apply_overrides,
    build_run,
    config_from_dict,
    load_path_config,
    load_track_config,
    packaged_config,
    parse_overrides,
    path_config_from_dict,
    run_track,
)
from curvtrack.mechanisms import RRArm
from curvtrack.settings import ApproachTangent, Driving, TrackerSettings

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"
DATA = REPO / "src" / "curvtrack" / "data"
PAPER_NAMES = ("paper_table1", "paper_curvature_0009", "paper_position_3mm")
TRACK_CONFIGS = sorted(CONFIGS.glob("*.yaml"))
PATH_CONFIGS = sorted((CONFIGS / "paths").glob("*.yaml"))

#: Table 1 of the paper, as literal numbers.
TABLE1 = {
    "position_error_limit": 10.0,
    "tangential_error_limit_deg": 5.0,
    "speed_ratio_limit": 25.0,
    "increment_large_deg": 1.5,
    "increment_small_deg": 0.5,
    "curvature_limit": 0.0015,
    "curvature_rate_limit": 0.0015,
    "theta_gain": 0.5,
}

POSITIVE_TRACKER_KEYS = tuple(TABLE1)


def paper() -> dict[str, Any]:
    """The paper's config as plain data, read from the package."""
    data: dict[str, Any] = yaml.safe_load((DATA / "paper_table1.yaml").read_text())
    return data


def one_line(exc: pytest.ExceptionInfo[ConfigError]) -> str:
    text = str(exc.value)
    assert "\n" not in text
    assert text == f"{exc.value.key}: {exc.value.problem}"
    return text


def config_error(data: dict[str, Any], match: str, **kwargs: Any) -> str:
    """The message of the ConfigError that validating ``data`` raises."""
    with pytest.raises(ConfigError, match=match) as exc:
        config_from_dict(data, **kwargs)
    return one_line(exc)


def build_error(data: dict[str, Any], match: str) -> str:
    config = config_from_dict(data)
    with pytest.raises(ConfigError, match=match) as exc:
        build_run(config)
    return one_line(exc)


def with_path(path: dict[str, Any], **mechanism: Any) -> dict[str, Any]:
    """The paper's arm, started by inverse kinematics, on another path."""
    data = paper()
    data["path"] = path
    data["mechanism"] = {"type": "rr", "l1": 500.0, "l2": 500.0, "elbow": "positive"}
    data["mechanism"].update(mechanism)
    return data


def write(tmp_path: Path, text: str, name: str = "config.yaml") -> Path:
    file = tmp_path / name
    file.write_text(text)
    return file


CIRCLE = {"type": "circle", "center": [500.0, 300.0], "radius": 200.0}
CIRCLE |= {"start_deg": 0.0, "sweep_deg": 360.0}
LINE = {"type": "line", "start": [800.0, -100.0], "end": [-100.0, 800.0]}
WAYPOINTS = {"type": "waypoints", "points": [[700.0, 0.0], [600.0, 300.0], [400.0, 500.0]]}


# -- the file ----------------------------------------------------------------------------------


def test_malformed_yaml(tmp_path: Path) -> None:
    file = write(tmp_path, "name: x\nmechanism:\n  l1: [1, 2\n  l2: 3\n")
    with pytest.raises(ConfigError, match=r"malformed YAML at line \d+, column \d+: ") as exc:
        load_track_config(file)
    assert one_line(exc).startswith(f"{file}: ")


def test_a_file_read_again_is_its_text_now_and_each_read_its_own_data(tmp_path: Path) -> None:
    """The parse of a text is kept for the process: a file read again gives the text it
    holds now, a malformed one fails each time, and each caller's data is its own."""
    from curvtrack.config import _read_yaml_file

    file = write(tmp_path, "a: {b: [1, 2.5, x]}\nc: !!set {p, q}\nd: !!omap [{k: [1]}]\n")
    first, _, _ = _read_yaml_file(file)
    second, _, _ = _read_yaml_file(file)
    expected = {"a": {"b": [1, 2.5, "x"]}, "c": {"p", "q"}, "d": [("k", [1])]}
    assert first == second == expected
    first["a"]["b"].append(3)  # type: ignore[index]
    first["c"].add("r")  # type: ignore[index]
    first["d"][0][1].append(2)  # type: ignore[index]
    assert _read_yaml_file(file)[0] == second == expected
    write(tmp_path, "a: {b: [7]}\n")
    assert _read_yaml_file(file)[0] == {"a": {"b": [7]}}
    write(tmp_path, "a: [1\n")
    for _ in range(2):
        with pytest.raises(ConfigError, match="malformed YAML"):
            _read_yaml_file(file)


def test_duplicate_key_is_an_error(tmp_path: Path) -> None:
    file = write(tmp_path, "mechanism:\n  l1: 1.0\n  l1: 2.0\n")
    with pytest.raises(
        ConfigError, match=r"line 3, .*duplicate key 'l1' \(first given at line 2\)"
    ):
        load_track_config(file)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        # Aliases inside their own anchors: the data would contain itself.
        ("name: x\nextra: &x [*x]\n", r"an alias refers to its own anchor"),
        ("tracker: &t {again: *t}\n", r"an alias refers to its own anchor"),
        # Deeper than the parser's recursion, and deeper than any config.
        ("extra: " + "[" * 5000 + "]" * 5000 + "\n", r"malformed YAML: it nests more than 100"),
        ("extra: " + "[" * 150 + "]" * 150 + "\n", r"the document nests more than 100 levels"),
    ],
)
def test_a_document_that_contains_itself_or_nests_without_end_is_an_error(
    tmp_path: Path, text: str, message: str
) -> None:
    file = write(tmp_path, text)
    with pytest.raises(ConfigError, match=message) as exc:
        load_track_config(file)
    assert one_line(exc).startswith(f"{file}: ")


def _laughs(levels: int) -> str:
    """Aliases of aliases, each level twice the one before: 3 * 2**levels values."""
    lines = ["a0: &a0 [1, 2]"]
    lines += [f"a{k}: &a{k} [*a{k - 1}, *a{k - 1}]" for k in range(1, levels + 1)]
    return "\n".join(lines) + "\n"


def test_shared_aliases_are_walked_once() -> None:
    """Aliases of aliases share their nodes: the checks visit each node once. A document
    of some 260,000 values once expanded is taken, its nodes still shared."""
    from curvtrack.config import parse_yaml_text

    data = parse_yaml_text(_laughs(15), "laughs")
    assert isinstance(data, dict)
    assert data["a15"][0] is data["a14"]


@pytest.mark.parametrize("levels", [19, 39])
def test_aliases_that_expand_past_a_million_values_are_an_error(
    tmp_path: Path, levels: int
) -> None:
    """A "billion laughs" document: ten lines of aliases can stand for more values than
    memory holds, and the copy made of a config would expand them (a track config of 10**7
    values took 19 s and 600 MB to report its first unknown key). 2**19 * 3 values is just
    past the limit; 2**39 * 3 fails as fast."""
    file = write(tmp_path, _laughs(levels) + (CONFIGS / "paper_table1.yaml").read_text())
    with pytest.raises(
        ConfigError, match=r"holds more than 1,000,000 values once its aliases are expanded$"
    ) as exc:
        load_track_config(file)
    assert one_line(exc).startswith(f"{file}: ")


@pytest.mark.parametrize("text", ["", "\n", "# only a comment\n", "---\n"])
def test_empty_file(tmp_path: Path, text: str) -> None:
    with pytest.raises(ConfigError, match="empty config file") as exc:
        load_track_config(write(tmp_path, text))
    one_line(exc)


@pytest.mark.parametrize(
    ("text", "kind"), [("- a\n- b\n", "list"), ("just text\n", "str"), ("3\n", "int")]
)
def test_top_level_not_a_mapping(tmp_path: Path, text: str, kind: str) -> None:
    with pytest.raises(ConfigError, match=rf"top level must be a mapping.*\({kind}\)") as exc:
        load_track_config(write(tmp_path, text))
    one_line(exc)
    with pytest.raises(ConfigError, match=rf"top level must be a mapping.*\({kind}\)"):
        load_path_config(write(tmp_path, text))


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"nope\.yaml: no such file"):
        load_track_config(tmp_path / "nope.yaml")
    with pytest.raises(ConfigError, match="not a file"):
        load_track_config(tmp_path)


def test_a_dangling_link_names_its_target(tmp_path: Path) -> None:
    link = tmp_path / "link.yaml"
    link.symlink_to(tmp_path / "moved" / "paper.yaml")
    target = re.escape(str(tmp_path / "moved" / "paper.yaml"))
    with pytest.raises(
        ConfigError, match=rf"link\.yaml: no such file: a symbolic link to {target}, which does"
    ):
        load_track_config(link)


def test_exponent_numbers_are_floats(tmp_path: Path) -> None:
    """PyYAML reads ``1e-3`` as a string (YAML 1.1); the config loader as a float."""
    text = (DATA / "paper_table1.yaml").read_text()
    text = text.replace("curvature_limit: 0.0015", "curvature_limit: 1e-3")
    config = load_track_config(write(tmp_path, text))
    assert config.tracker.curvature_limit == 0.001


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        # YAML 1.1 (PyYAML) read these as 8, 90, 5, 10, 5430.5 and 1000.5.
        ("010", 10),
        ("1:30", "1:30"),
        ("0b101", "0b101"),
        ("1_0", "1_0"),
        ("1:30.5", "1:30.5"),
        ("1_000.5", "1_000.5"),
        ("0x1F", "0x1F"),
        # YAML 1.2's numbers, as YAML 1.1 reads them or better.
        ("-12", -12),
        ("+3", 3),
        ("1e-3", 0.001),
        ("-1.5E+3", -1500.0),
        (".5", 0.5),
        ("5.", 5.0),
        ("-.inf", -math.inf),
    ],
)
def test_numbers_are_yaml_1_2s(text: str, expected: object) -> None:
    """A number in a config means its decimal digits, or is text (which the config's
    check then refuses by name), with either of the loaders curvtrack reads with."""
    from curvtrack import config as config_module

    loaders = [config_module._YamlLoader, config_module._FastYamlLoader]
    for loader in [c for c in loaders if c is not None]:
        value = yaml.load(f"a: {text}\n", Loader=loader)["a"]
        assert value == expected, loader
        assert type(value) is type(expected), loader


def test_an_octal_looking_max_steps_is_decimal(tmp_path: Path) -> None:
    text = (DATA / "paper_table1.yaml").read_text()
    assert "max_steps: 5000" in text
    config = load_track_config(write(tmp_path, text.replace("max_steps: 5000", "max_steps: 010")))
    assert config.tracker.max_steps == 10


def test_name_defaults_to_the_stem(tmp_path: Path) -> None:
    data = paper()
    del data["name"]
    config = load_track_config(write(tmp_path, yaml.safe_dump(data), "my_run.yaml"))
    assert config.name == "my_run"
    config_error(data, r"^name: required key missing$")


# -- unknown keys --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("path", "where", "valid"),
    [
        ((), "<dict>", "mechanism, name, path, tracker"),
        (("mechanism",), "mechanism", "elbow, l1, l2, lambda0_deg, mu0_deg, type"),
        (("path",), "path", "coefficients, name, type, x_end, x_start"),
        (("tracker",), "tracker", ", ".join(sorted(TRACKER_KEYS))),
    ],
)
def test_unknown_key(path: tuple[str, ...], where: str, valid: str) -> None:
    data = paper()
    section = data
    for part in path:
        section = section[part]
    section["postion_error_limit"] = 1.0
    message = config_error(data, f"^{re.escape(where)}: unknown key 'postion_error_limit'")
    assert message.endswith(f"; valid keys: {valid}")


@pytest.mark.parametrize(
    ("path", "valid"),
    [
        (CIRCLE, "center, name, radius, start_deg, sweep_deg, type"),
        (LINE, "end, name, start, type"),
        (WAYPOINTS, "file, name, points, type"),
    ],
)
def test_unknown_key_in_each_path_type(path: dict[str, Any], valid: str) -> None:
    data = with_path(path | {"colour": "red"})
    config_error(data, rf"^path: unknown key 'colour'; valid keys: {valid}$")
    with pytest.raises(ConfigError, match=rf"^<dict>: unknown key 'colour'; valid keys: {valid}$"):
        path_config_from_dict(path | {"colour": "red"})


def test_tracker_keys_are_the_settings_fields() -> None:
    """The tracker schema is generated from TrackerSettings: same keys, same defaults."""
    from curvtrack.config import _TRACKER_MODEL

    schema = {key: f.default for key, f in _TRACKER_MODEL.model_fields.items()}
    assert schema == {f.name: f.default for f in dataclasses.fields(TrackerSettings)}
    assert tuple(f.name for f in dataclasses.fields(TrackerSettings)) == TRACKER_KEYS
    data = paper()
    data["tracker"] = {}
    assert config_from_dict(data).tracker == TrackerSettings()
    del data["tracker"]
    assert config_from_dict(data).tracker == TrackerSettings()
    data["tracker"] = None
    assert config_from_dict(data).tracker == TrackerSettings()


# -- wrong types ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("tracker.position_error_limit", "10", r"expected a number, got '10' \(str\)"),
        ("tracker.position_error_limit", True, r"expected a number, got True \(bool\)"),
        ("tracker.position_error_limit", [10.0], r"expected a number, got \[10\.0\] \(list\)"),
        ("tracker.position_error_limit", None, r"expected a number, got None"),
        ("tracker.max_steps", 10.5, r"expected an integer, got 10\.5 \(float\)"),
        ("tracker.max_steps", False, r"expected an integer, got False \(bool\)"),
        ("tracker.max_steps", "100", r"expected an integer, got '100' \(str\)"),
        ("tracker.initial_driving", "nu", r"expected 'lambda' or 'mu', got 'nu' \(str\)"),
        ("tracker.approach_tangent", 1, r"expected 'current' or 'desired', got 1 \(int\)"),
        ("mechanism.l1", "500", r"expected a number, got '500' \(str\)"),
        ("mechanism.l2", True, r"expected a number, got True \(bool\)"),
        ("mechanism.lambda0_deg", "-10", r"expected a number, got '-10' \(str\)"),
        ("mechanism.type", "prismatic", r"expected 'rr', got 'prismatic'"),
        ("path.x_start", [1.0, 2.0], r"expected a number, got \[1\.0, 2\.0\] \(list\)"),
        ("path.coefficients", "946.4", r"expected a list, got '946\.4' \(str\)"),
        ("path.coefficients.1", "x", r"expected a number, got 'x' \(str\)"),
        ("path.name", 3, r"expected a string, got 3 \(int\)"),
        ("path.name", "", r"expected a non-empty string"),
        ("name", ["a"], r"expected a string"),
        ("mechanism", 3, r"expected a mapping, got 3 \(int\)"),
        ("path", "cubic", r"expected a mapping, got 'cubic' \(str\)"),
        ("tracker", [1], r"expected a mapping of tracker settings, got \[1\] \(list\)"),
    ],
)
def test_wrong_type(key: str, value: object, match: str) -> None:
    message = config_error(apply_overrides(paper(), {key: value}), f"^{re.escape(key)}: {match}")
    assert "\n" not in message


@pytest.mark.parametrize(
    ("path", "key", "value", "match"),
    [
        (CIRCLE, "center", [1.0], r"expected a point \[x, y\] in mm, got \[1\.0\] \(list\)"),
        (CIRCLE, "center", "500, 300", r"expected a point \[x, y\] in mm"),
        (CIRCLE, "center.1", "300", r"expected a number, got '300' \(str\)"),
        (CIRCLE, "radius", "200", r"expected a number, got '200' \(str\)"),
        (LINE, "end", [1.0, 2.0, 3.0], r"expected a point \[x, y\]"),
        (WAYPOINTS, "points.2.1", True, r"expected a number, got True \(bool\)"),
        (WAYPOINTS, "points", 7, r"expected a list, got 7 \(int\)"),
    ],
)
def test_wrong_type_in_path(path: dict[str, Any], key: str, value: object, match: str) -> None:
    data = apply_overrides(with_path(copy.deepcopy(path)), {f"path.{key}": value})
    config_error(data, rf"^path\.{re.escape(key)}: {match}")


# -- ranges: the constructors' checks, keyed -----------------------------------------------------


@pytest.mark.parametrize("key", POSITIVE_TRACKER_KEYS)
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_limits_must_be_positive(key: str, value: float) -> None:
    data = apply_overrides(paper(), {f"tracker.{key}": value})
    message = config_error(data, rf"^tracker\.{key}: `{key} > 0` must hold, but got {key}=")
    assert message.endswith(repr(data["tracker"][key]))


@pytest.mark.parametrize("key", [*POSITIVE_TRACKER_KEYS, "step_rule_lookahead"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_numbers(key: str, value: float) -> None:
    data = apply_overrides(paper(), {f"tracker.{key}": value})
    config_error(data, rf"^tracker\.{key}: expected a finite number, got {value}")


@pytest.mark.parametrize("text", [".nan", ".inf", "-.inf", "1e400"])
def test_non_finite_numbers_from_yaml(tmp_path: Path, text: str) -> None:
    file = write(tmp_path, (DATA / "paper_table1.yaml").read_text())
    with pytest.raises(ConfigError, match=r"^mechanism\.l1: expected a finite number"):
        load_track_config(file, [f"mechanism.l1={text}"])


@pytest.mark.parametrize(
    ("key", "top", "over", "unit"),
    [
        ("position_error_limit", 1e9, 1e308, "mm"),  # its overshoot overflowed to -inf
        ("step_rule_lookahead", 1e9, 2e9, "mm"),
        ("boundary_margin", 1e9, 2e9, "mm"),
        ("tangential_error_limit_deg", 180.0, 400.0, "degrees"),
        ("increment_large_deg", 180.0, 1000.0, "degrees"),
        ("increment_small_deg", 180.0, 180.5, "degrees"),
    ],
)
def test_lengths_and_angles_of_the_tracker_have_an_upper_bound(
    key: str, top: float, over: float, unit: str
) -> None:
    data = paper()
    if key == "increment_small_deg":
        data = apply_overrides(data, {"tracker.increment_large_deg": 180.0})
    bound = "1e9" if top == 1e9 else "180"
    message = config_error(
        apply_overrides(data, {f"tracker.{key}": over}),
        rf"^tracker\.{key}: `{key} <= {bound}` must hold \({unit}\), but got {key}=",
    )
    assert message.endswith(repr(over))
    config = config_from_dict(apply_overrides(data, {f"tracker.{key}": top}))
    assert getattr(config.tracker, key) == top  # the bound itself is a setting


def test_the_initial_pose_is_reduced_to_within_a_turn() -> None:
    """At 1e308 degrees lambda0 + mu0 lost mu0 to rounding, and C was put at the wrong
    distance from the base. A pose a turn away is the same pose, exactly."""
    base = build_run(config_from_dict(paper()))
    turned = build_run(
        config_from_dict(apply_overrides(paper(), {"mechanism.lambda0_deg": -370.0}))
    )
    assert turned.lam0 == base.lam0 == math.radians(-10.0)
    far = apply_overrides(paper(), {"mechanism.lambda0_deg": 1e308})
    lam = math.radians(math.fmod(1e308, 360.0))
    with pytest.raises(ConfigError) as info:
        build_run(config_from_dict(far))
    x, y = RRArm(l1=500.0, l2=500.0).position(lam, math.radians(20.0))
    assert f"puts C at ({x:.3f}, {y:.3f}) mm" in str(info.value)
    assert math.hypot(x, y) == pytest.approx(1000.0 * math.cos(math.radians(10.0)))


def test_other_tracker_ranges() -> None:
    config_error(
        apply_overrides(paper(), {"tracker.max_steps": 0}),
        r"^tracker\.max_steps: `1 <= max_steps <= 1000000000` must hold, but got max_steps=0$",
    )
    config_error(
        apply_overrides(paper(), {"tracker.boundary_margin": -0.5}),
        r"^tracker\.boundary_margin: `boundary_margin >= 0` must hold",
    )
    config_error(
        apply_overrides(paper(), {"tracker.increment_small_deg": 2.0}),
        r"^tracker\.increment_small_deg: `increment_small_deg <= increment_large_deg` must "
        r"hold, but got \(increment_small_deg=2\.0, increment_large_deg=1\.5\)$",
    )


@pytest.mark.parametrize("key", ["l1", "l2"])
@pytest.mark.parametrize("value", [0.0, -500.0])
def test_link_lengths_positive(key: str, value: float) -> None:
    data = apply_overrides(paper(), {f"mechanism.{key}": value})
    config_error(data, rf"^mechanism\.{key}: `{key} > 0` must hold, but got {key}={value}$")


@pytest.mark.parametrize(
    ("path", "override", "match"),
    [
        (CIRCLE, {"radius": 0.0}, r"^path\.radius: `radius > 0` must hold, but got radius=0\.0$"),
        (CIRCLE, {"radius": -5.0}, r"^path\.radius: `radius > 0` must hold"),
        (CIRCLE, {"sweep_deg": 0.0}, r"^path\.sweep_deg: `sweep_deg != 0` must hold"),
        (CIRCLE, {"sweep_deg": 400.0}, r"^path\.sweep_deg: .*360"),
        (LINE, {"end": [800.0, -100.0]}, r"^path\.start: `start != end` must hold"),
        (WAYPOINTS, {"points": [[1.0, 2.0]]}, r"^path\.points: .*at least two points"),
        (WAYPOINTS, {"points": []}, r"^path\.points: .*at least two points"),
        (
            {"type": "polynomial", "coefficients": [], "x_start": 0.0, "x_end": 1.0},
            {},
            r"^path\.coefficients: `coefficients` must hold at least one value",
        ),
        (
            {"type": "polynomial", "coefficients": [1.0], "x_start": 5.0, "x_end": 5.0},
            {},
            r"^path\.x_start: `x_start != x_end` must hold",
        ),
        # A path 1e100 mm long reported 0 mm reachable, 1e307 mm a NaN length.
        (
            {"type": "polynomial", "coefficients": [1.0], "x_start": 5.0, "x_end": -1e100},
            {},
            r"^path\.x_end: `0\.001 <= \|x_end - x_start\| <= 1e9` must hold \(mm\)",
        ),
    ],
)
def test_path_constructor_errors(
    path: dict[str, Any], override: dict[str, Any], match: str
) -> None:
    config_error(with_path(path | override), match)
    with pytest.raises(ConfigError, match=match.replace(r"^path\.", "^")):
        path_config_from_dict(path | override)


# -- path types ----------------------------------------------------------------------------------


def test_unknown_path_type() -> None:
    message = config_error(
        apply_overrides(paper(), {"path.type": "spiral"}),
        r"^path\.type: unknown path type 'spiral' \(str\); valid path types: ",
    )
    assert message.endswith(", ".join(PATH_TYPES))
    with pytest.raises(ConfigError, match=r"^type: unknown path type 'spiral'"):
        path_config_from_dict({"type": "spiral"})


def test_missing_path_type() -> None:
    data = paper()
    del data["path"]["type"]
    config_error(data, r"^path\.type: required key missing; valid path types: polynomial")


def test_missing_path_key() -> None:
    data = paper()
    del data["path"]["x_end"]
    config_error(data, r"^path\.x_end: required key missing$")
    config_error(with_path({"type": "circle", "center": [0.0, 0.0]}), r"^path\.radius: required")


def test_waypoints_points_or_file() -> None:
    both = WAYPOINTS | {"file": "/tmp/points.csv"}
    config_error(with_path(both), r"^path: give exactly one of 'points' or 'file'; got both$")
    config_error(
        with_path({"type": "waypoints"}),
        r"^path: give exactly one of 'points' or 'file'; got neither$",
    )


def test_a_path_read_from_a_file_is_built_again_once_the_file_changes(tmp_path: Path) -> None:
    """Equal path sections share one path object while the file they read is the same;
    once it changes on disk (size or time), the path is built from its new rows."""
    from curvtrack.config import build_path

    csv = tmp_path / "points.csv"
    csv.write_text("x,y\n700,0\n600,300\n400,500\n")
    config = path_config_from_dict({"type": "waypoints", "file": str(csv)})
    first = build_path(config)
    assert build_path(config) is first
    assert first.point(first.length) == pytest.approx((400.0, 500.0), abs=5.0)
    stamp = csv.stat().st_mtime_ns
    csv.write_text("x,y\n700,0\n600,300\n450,550\n")
    os.utime(csv, ns=(stamp + 10**9, stamp + 10**9))
    second = build_path(config)
    assert second is not first
    assert second.point(second.length) == pytest.approx((450.0, 550.0), abs=5.0)
    assert build_path(config) is second


def test_missing_csv(tmp_path: Path) -> None:
    text = yaml.safe_dump(with_path({"type": "waypoints", "file": "data/nope.csv"}))
    file = write(tmp_path, text)
    with pytest.raises(ConfigError, match=r"^path\.file: .*nope\.csv.* does not exist") as exc:
        load_track_config(file)
    assert str(tmp_path / "data" / "nope.csv") in one_line(exc)


def test_a_csv_that_is_a_folder_or_not_utf8_is_named(tmp_path: Path) -> None:
    (tmp_path / "points").mkdir()
    (tmp_path / "latin1.csv").write_bytes(b"x,y\n1,2\n\xe9,4\n")
    for name, match in [
        ("points", r"points' is a folder, not a file$"),
        ("latin1.csv", r"latin1\.csv' is not UTF-8 text \(invalid continuation byte\)$"),
    ]:
        file = write(tmp_path, yaml.safe_dump(with_path({"type": "waypoints", "file": name})))
        with pytest.raises(ConfigError, match=rf"^path\.file: waypoints file '.*{match}") as exc:
            load_track_config(file)
        one_line(exc)


@pytest.mark.parametrize(
    "override",
    [
        {"name": ".."},
        {"name": "."},
        {"name": "/tmp/elsewhere"},
        {"name": "../up"},
        {"name": "a\\b"},
    ],
)
def test_a_name_must_not_lead_out_of_its_folder(override: dict[str, str]) -> None:
    """``runs/<name>`` is where ``track`` writes by default: a name must be a plain one."""
    config_error(
        apply_overrides(paper(), override),
        r"^name: must be a plain name \(no '/', no '\\', not '\.' or '\.\.'\), but got ",
    )


@pytest.mark.parametrize(
    ("name", "match"),
    [
        ("a\nb", r"^name: must be printable \(no control characters\), but got 'a\\nb'$"),
        ("run\x1b[31m", r"^name: must be printable .*, but got 'run\\x1b\[31m'$"),
        (" paper", r"^name: must not start or end with white space, but got ' paper'$"),
        ("paper\t", r"^name: must be printable"),
    ],
)
def test_a_name_must_be_printable_and_trimmed(name: str, match: str) -> None:
    """A name is a folder's in ``runs/``: a newline or an escape in it garbles listings,
    and ``' paper'`` is a folder told apart from ``paper`` by nobody."""
    config_error(apply_overrides(paper(), {"name": name}), match)


def test_inner_spaces_and_letters_beyond_ascii_make_a_plain_name() -> None:
    config = config_from_dict(apply_overrides(paper(), {"name": "Bahn für Fig 7"}))
    assert config.name == "Bahn für Fig 7"


def test_a_path_name_must_be_plain_too() -> None:
    """A path's name names tuning's ``best_<path>.yaml``."""
    config_error(apply_overrides(paper(), {"path.name": "a/b"}), r"^path\.name: must be a plain")


@pytest.mark.parametrize(
    ("csv", "match"),
    [
        ("x,y\n1,2\n", r"at least two rows"),
        ("a,b\n1,2\n3,4\n", r"no column 'x'"),
        ("x,y\n1,2\n3,four\n", r"row 2: y must be a number"),
        ("", r"is empty"),
    ],
)
def test_bad_csv(tmp_path: Path, csv: str, match: str) -> None:
    (tmp_path / "points.csv").write_text(csv)
    file = write(tmp_path, yaml.safe_dump(with_path({"type": "waypoints", "file": "points.csv"})))
    with pytest.raises(ConfigError, match=rf"^path\.file: .*points\.csv.*{match}") as exc:
        load_track_config(file)
    one_line(exc)


def test_relative_csv_needs_a_directory(tmp_path: Path) -> None:
    data = with_path({"type": "waypoints", "file": "points.csv"})
    config_error(data, r"^path\.file: relative path 'points\.csv' but no config directory")
    (tmp_path / "points.csv").write_text("x,y\n700,0\n600,300\n400,500\n")
    config = config_from_dict(data, source_dir=tmp_path)
    assert isinstance(config.path, WaypointsPathConfig)
    assert config.path.file == (tmp_path / "points.csv").resolve()


def test_csv_resolved_against_the_config_file(tmp_path: Path) -> None:
    config = load_track_config(CONFIGS / "waypoints_csv.yaml")
    assert isinstance(config.path, WaypointsPathConfig)
    assert config.path.file == (CONFIGS / "data" / "waypoints.csv").resolve()
    assert config.resolved()["path"]["file"] == str((CONFIGS / "data" / "waypoints.csv").resolve())
    # The resolved config runs the same from anywhere.
    moved = write(tmp_path, config.to_yaml(), "elsewhere.yaml")
    assert load_track_config(moved) == config.model_copy(update={"name": "waypoints_csv"})


# -- the pose, the reach -------------------------------------------------------------------------


def test_pose_and_elbow_both() -> None:
    data = apply_overrides(paper(), {"mechanism.elbow": "positive"})
    config_error(data, r"^mechanism: give either the initial pose .* or elbow, not both")


def test_pose_and_elbow_neither() -> None:
    data = paper()
    del data["mechanism"]["lambda0_deg"], data["mechanism"]["mu0_deg"]
    config_error(data, r"^mechanism: give the initial pose \(lambda0_deg and mu0_deg\) or elbow")


def test_half_a_pose() -> None:
    data = paper()
    del data["mechanism"]["mu0_deg"]
    config_error(data, r"^mechanism\.mu0_deg: required with lambda0_deg")


def test_bad_elbow() -> None:
    data = with_path(CIRCLE, elbow="up")
    config_error(data, r"^mechanism\.elbow: expected 'positive' or 'negative', got 'up'")


def test_initial_pose_too_far_from_the_path() -> None:
    data = apply_overrides(paper(), {"mechanism.mu0_deg": 15.0})
    config = config_from_dict(data)
    for call in (build_run, run_track):
        with pytest.raises(ConfigError, match=r"^mechanism: .*lambda0_deg.*mu0_deg") as exc:
            call(config)
        message = one_line(exc)
        assert "tracker.position_error_limit=10.0" in message
    # A larger limit lets the same pose start.
    assert build_run(config_from_dict(apply_overrides(data, {"tracker.position_error_limit": 50})))


def test_initial_pose_on_the_boundary() -> None:
    data = apply_overrides(paper(), {"mechanism.lambda0_deg": 0.0, "mechanism.mu0_deg": 0.0})
    build_error(data, r"^mechanism: the initial pose .* within tracker\.boundary_margin")


def test_path_out_of_reach() -> None:
    far = CIRCLE | {"center": [1500.0, 0.0]}
    message = build_error(with_path(far), r"^path: the path starts at \(1700, 0\) mm")
    assert "outside the arm's reach [0, 1000] mm" in message
    inside = with_path(CIRCLE, l2=300.0)  # annulus [200, 800]; the circle starts at r = 761
    assert build_run(config_from_dict(inside))
    hole = with_path(LINE | {"start": [50.0, 50.0]}, l2=300.0)
    build_error(hole, r"^path: the path starts at \(50, 50\) mm, 70\.7107 mm .*\[200, 800\] mm")
    with pytest.raises(ConfigError, match=r"^path: the path starts at \(1700, 0\)"):
        run_track(config_from_dict(with_path(far)))


def test_paper_path_start_outside_the_reach() -> None:
    build_error(
        apply_overrides(paper(), {"path.x_start": 1100.0}), r"^path: the path starts at \(1100, "
    )


@pytest.mark.parametrize(("elbow", "sign"), [("positive", 1.0), ("negative", -1.0)])
def test_elbow_starts_at_the_path_start(elbow: str, sign: float) -> None:
    setup = build_run(config_from_dict(with_path(CIRCLE, elbow=elbow)))
    assert math.copysign(1.0, setup.mu0) == sign
    x, y = setup.mechanism.position(setup.lam0, setup.mu0)
    assert (x, y) == pytest.approx((700.0, 300.0), abs=1e-9)


def test_build_run_paper() -> None:
    setup = build_run(load_track_config(CONFIGS / "paper_table1.yaml"))
    assert setup.lam0 == pytest.approx(math.radians(-10.0))
    assert setup.mu0 == pytest.approx(math.radians(20.0))
    assert {key: getattr(setup.settings, key) for key in TABLE1} == TABLE1
    assert setup.path.start == pytest.approx((984.807753012208, 0.0015), abs=1e-3)
    with pytest.raises(dataclasses.FrozenInstanceError, match="cannot assign to field 'lam0'"):
        setup.lam0 = 0.0  # type: ignore[misc]


# -- overrides -----------------------------------------------------------------------------------


def test_override_changes_exactly_the_named_value(tmp_path: Path) -> None:
    file = CONFIGS / "paper_table1.yaml"
    before = load_track_config(file).resolved()
    after = load_track_config(file, ["tracker.position_error_limit=3"]).resolved()
    assert after["tracker"]["position_error_limit"] == 3.0
    after["tracker"]["position_error_limit"] = 10.0
    assert after == before


@pytest.mark.parametrize(
    ("override", "key", "expected"),
    [
        ("tracker.position_error_limit=3", "position_error_limit", 3.0),
        ("tracker.curvature_limit=9e-4", "curvature_limit", 0.0009),
        ("tracker.approach_tangent=desired", "approach_tangent", ApproachTangent.DESIRED),
        ("tracker.initial_driving= mu ", "initial_driving", Driving.MU),
        ("tracker.max_steps=200", "max_steps", 200),
    ],
)
def test_override_values_are_yaml(override: str, key: str, expected: object) -> None:
    config = load_track_config(CONFIGS / "paper_table1.yaml", [override])
    assert getattr(config.tracker, key) == expected


def test_overrides_of_sections_and_lists() -> None:
    file = CONFIGS / "circle_loop.yaml"
    config = load_track_config(file, ["path.center.0=450", "name=moved"])
    assert isinstance(config.path, CirclePathConfig)
    assert config.path.center == (450.0, 300.0)
    assert config.name == "moved"
    line = "path={type: line, start: [800, -100], end: [-100, 800]}"
    assert isinstance(load_track_config(file, [line]).path, LinePathConfig)
    pose = ["mechanism.elbow=null", "mechanism.lambda0_deg=0", "mechanism.mu0_deg=90"]
    assert load_track_config(file, pose).mechanism.mu0_deg == 90.0


def test_override_creates_a_missing_section() -> None:
    data = paper()
    del data["tracker"]
    out = apply_overrides(data, {"tracker.theta_gain": 0.25})
    assert out["tracker"] == {"theta_gain": 0.25}
    assert "tracker" not in data  # the input is not changed
    assert config_from_dict(out).tracker.theta_gain == 0.25


def test_apply_overrides_does_not_change_its_input() -> None:
    data = paper()
    original = copy.deepcopy(data)
    out = apply_overrides(data, {"path.coefficients.0": 900.0, "mechanism.l1": 400.0})
    assert data == original
    assert out["path"]["coefficients"][0] == 900.0
    assert out["mechanism"]["l1"] == 400.0


def test_unknown_override_key() -> None:
    file = CONFIGS / "paper_table1.yaml"
    with pytest.raises(ConfigError, match=r"^tracker: unknown key 'postion_error_limit'; valid"):
        load_track_config(file, ["tracker.postion_error_limit=3"])
    with pytest.raises(ConfigError, match=r": unknown key 'trackr'; valid keys: mechanism, name"):
        load_track_config(file, ["trackr.position_error_limit=3"])


@pytest.mark.parametrize(
    ("override", "match"),
    [
        ("tracker.position_error_limit", r"^--set: expected dotted\.key=value, got "),
        ("=3", r"^--set: expected dotted\.key=value, got '=3'"),
        ("tracker..x=3", r"^--set tracker\.\.x: malformed key"),
        ("tracker.x.=3", r"^--set tracker\.x\.: malformed key"),
        ("path.center=[1, 2", r"^--set path\.center: malformed YAML at line 1"),
        (
            "tracker.position_error_limit.x=3",
            r"^tracker\.position_error_limit\.x: cannot set: tracker\.position_error_limit is "
            r"10\.0 \(float\), not a mapping or list",
        ),
        (
            "path.coefficients.7=3",
            r"^path\.coefficients\.7: no item '7' in path\.coefficients, a list of 4 items$",
        ),
        ("path.coefficients.x=3", r"^path\.coefficients\.x: .*no item 'x'"),
    ],
)
def test_bad_override(override: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match) as exc:
        load_track_config(CONFIGS / "paper_table1.yaml", [override])
    one_line(exc)


def test_override_given_twice() -> None:
    with pytest.raises(ConfigError, match=r"^--set name: given more than once$"):
        parse_overrides(["name=a", "name=b"])
    with pytest.raises(TypeError, match="sequence"):
        parse_overrides("name=a")


@pytest.mark.parametrize(
    "overrides",
    [
        ["tracker.max_steps=5", "tracker={}"],
        ["tracker={}", "tracker.max_steps=5"],  # either order: neither is silently lost
    ],
)
def test_overrides_one_inside_another_are_refused(overrides: list[str]) -> None:
    """``tracker={}`` after ``tracker.max_steps=5`` dropped the first without a word."""
    with pytest.raises(
        ConfigError,
        match=r"^--set tracker\.max_steps: lies inside --set tracker, and one would replace "
        r"the other$",
    ):
        parse_overrides(overrides)
    # Keys that only share a beginning are apart.
    assert parse_overrides(["tracker.max_steps=5", "tracker.max_steps_x=1"]) == {
        "tracker.max_steps": 5,
        "tracker.max_steps_x": 1,
    }


def test_parse_overrides() -> None:
    parsed = parse_overrides(["a.b=3", "c=x=y", "d=", "e=[1, 2.5]", "f='7'"])
    assert parsed == {"a.b": 3, "c": "x=y", "d": None, "e": [1, 2.5], "f": "7"}


# -- round trip ----------------------------------------------------------------------------------


@pytest.mark.parametrize("file", TRACK_CONFIGS, ids=lambda p: p.name)
def test_resolved_round_trip(tmp_path: Path, file: Path) -> None:
    config = load_track_config(file)
    resolved = config.resolved()
    assert config_from_dict(resolved) == config
    assert set(resolved["tracker"]) == set(TRACKER_KEYS)
    # Plain YAML data: safe_dump accepts it, and loading the dump gives the same config.
    again = load_track_config(write(tmp_path, yaml.safe_dump(resolved), "again.yaml"))
    assert again == config
    assert again.resolved() == resolved
    assert load_track_config(write(tmp_path, config.to_yaml(), "b.yaml")) == config


def test_round_trip_runs_identically(tmp_path: Path) -> None:
    config = load_track_config(CONFIGS / "paper_position_3mm.yaml")
    again = load_track_config(write(tmp_path, config.to_yaml()))
    first, second = run_track(config), run_track(again)
    assert first.summary == second.summary
    assert first.log.x == second.log.x


def test_resolved_uses_plain_types() -> None:
    resolved = load_track_config(CONFIGS / "paper_table1.yaml").resolved()
    tracker = resolved["tracker"]
    assert type(tracker["initial_driving"]) is str
    assert type(tracker["max_steps"]) is int
    assert resolved["path"]["coefficients"] == [946.4, -1.0e-3, 1.0e-5, -1.0e-6]
    assert "elbow" not in resolved["mechanism"]


def test_track_config_is_frozen_and_hashable() -> None:
    config = load_track_config(CONFIGS / "paper_table1.yaml")
    with pytest.raises(ValueError, match="frozen"):
        config.name = "other"
    assert hash(config) == hash(load_track_config(CONFIGS / "paper_table1.yaml"))


# -- the shipped configs ------------------------------------------------------------------------


def check_paper_arm_and_path(config: TrackConfig) -> None:
    mechanism = config.mechanism
    assert (mechanism.type, mechanism.l1, mechanism.l2) == ("rr", 500.0, 500.0)
    assert (mechanism.lambda0_deg, mechanism.mu0_deg, mechanism.elbow) == (-10.0, 20.0, None)
    path = config.path
    assert path.type == "polynomial"
    assert path.coefficients == (946.4, -0.001, 0.00001, -0.000001)
    assert path.x_start == 500.0 * (math.cos(math.radians(-10.0)) + math.cos(math.radians(10.0)))
    assert path.x_start == 984.807753012208
    assert path.x_end == -300.0


def test_paper_table1() -> None:
    config = load_track_config(CONFIGS / "paper_table1.yaml")
    assert config.name == "paper_table1"
    check_paper_arm_and_path(config)
    for key, value in TABLE1.items():
        assert getattr(config.tracker, key) == value, key


def test_paper_curvature_0009() -> None:
    config = load_track_config(CONFIGS / "paper_curvature_0009.yaml")
    check_paper_arm_and_path(config)
    expected = TABLE1 | {"curvature_limit": 0.0009, "curvature_rate_limit": 0.0009}
    for key, value in expected.items():
        assert getattr(config.tracker, key) == value, key


def test_paper_position_3mm() -> None:
    config = load_track_config(CONFIGS / "paper_position_3mm.yaml")
    check_paper_arm_and_path(config)
    for key, value in (TABLE1 | {"position_error_limit": 3.0}).items():
        assert getattr(config.tracker, key) == value, key


def test_paper_variations_differ_only_as_the_paper_says() -> None:
    base = load_track_config(CONFIGS / "paper_table1.yaml").resolved()
    for name, changed in [
        ("paper_curvature_0009", {"curvature_limit": 0.0009, "curvature_rate_limit": 0.0009}),
        ("paper_position_3mm", {"position_error_limit": 3.0}),
    ]:
        other = load_track_config(CONFIGS / f"{name}.yaml").resolved()
        assert other["name"] == name
        assert other["tracker"] == base["tracker"] | changed
        assert {k: v for k, v in other.items() if k not in ("name", "tracker")} == {
            k: v for k, v in base.items() if k not in ("name", "tracker")
        }


@pytest.mark.parametrize("name", PAPER_NAMES)
def test_configs_symlink_to_the_package_data(name: str) -> None:
    link = CONFIGS / f"{name}.yaml"
    assert link.is_symlink()
    assert os.readlink(link) == f"../src/curvtrack/data/{name}.yaml"
    assert link.resolve() == (DATA / f"{name}.yaml").resolve()
    # The installed package data (site-packages, or src/ when installed editable) is the
    # same file as the one in the repository.
    assert packaged_config(name).read_text() == (DATA / f"{name}.yaml").read_text()
    assert load_track_config(packaged_config(name)) == load_track_config(link)


def test_packaged_config_unknown_name() -> None:
    with pytest.raises(ConfigError, match=r"^paper: no packaged config .*valid names: paper_"):
        packaged_config("paper")


@pytest.mark.parametrize("file", TRACK_CONFIGS, ids=lambda p: p.name)
def test_shipped_track_configs_run(file: Path) -> None:
    result = run_track(load_track_config(file))
    summary = result.summary
    expected = "workspace_boundary" if file.name.startswith("paper_") else "path_end"
    assert summary.termination == expected
    assert summary.coverage > 0.99
    assert summary.max_position_error < 2.0 * result.settings.position_error_limit


def test_shipped_configs_are_all_there() -> None:
    names = {p.name for p in TRACK_CONFIGS}
    assert names == {f"{n}.yaml" for n in PAPER_NAMES} | {"circle_loop.yaml", "waypoints_csv.yaml"}
    assert {p.name for p in PATH_CONFIGS} == {"sine.yaml", "circle.yaml", "line.yaml", "paper.yaml"}


@pytest.mark.parametrize("file", PATH_CONFIGS, ids=lambda p: p.name)
def test_path_configs_load_and_run(file: Path) -> None:
    path = load_path_config(file)
    assert path.name == file.stem
    assert path_config_from_dict(path.resolved()) == path
    assert yaml.safe_load(yaml.safe_dump(path.resolved())) == path.resolved()
    arm = load_track_config(CONFIGS / "circle_loop.yaml")
    result = run_track(arm.with_path(path))
    assert result.summary.coverage > 0.99


def test_path_configs_are_what_they_say() -> None:
    circle = load_path_config(CONFIGS / "paths" / "circle.yaml")
    assert isinstance(circle, CirclePathConfig)
    assert (circle.center, circle.radius, abs(circle.sweep_deg)) == ((500.0, 300.0), 200.0, 360.0)
    sine = load_path_config(CONFIGS / "paths" / "sine.yaml")
    assert isinstance(sine, WaypointsPathConfig)
    assert sine.points is not None
    assert len(sine.points) == 30
    assert all(0.0 < math.hypot(x, y) < 1000.0 for x, y in sine.points)
    paper_path = load_path_config(CONFIGS / "paths" / "paper.yaml")
    assert paper_path == load_track_config(CONFIGS / "paper_table1.yaml").path


def test_path_config_name_defaults_to_the_stem(tmp_path: Path) -> None:
    file = write(tmp_path, "type: line\nstart: [800, -100]\nend: [-100, 800]\n", "diag.yaml")
    assert load_path_config(file).name == "diag"
    assert path_config_from_dict(LINE).name == "line"
    with pytest.raises(ConfigError, match=r"^radius: `radius > 0` must hold"):
        load_path_config(CONFIGS / "paths" / "circle.yaml", ["radius=0"])


def test_config_error_is_a_value_error() -> None:
    error = ConfigError("a.b", "some\nproblem  here", origin="x.yaml")
    assert isinstance(error, ValueError)
    assert str(error) == "a.b: some problem here"
    assert (error.key, error.origin) == ("a.b", "x.yaml")


def test_the_api_names_an_argument_of_the_wrong_kind() -> None:
    from curvtrack.config import run_track

    with pytest.raises(TypeError, match=r"^an override's key must be a dotted string, but got 3$"):
        apply_overrides(paper(), {3: 1})  # type: ignore[dict-item]
    with pytest.raises(
        TypeError, match=r"^`config` must be a TrackConfig \(see config_from_dict\)"
    ):
        run_track(paper())  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("value", "limit", "text"),
    [
        (10.0000004, 10.0, "10.0000004"),  # .6g alone read "10", as if at the limit
        (12.345678, 10.0, "12.3457"),
        (100.00000000000001, 100.0, "100.00000000000001"),
        (0.1 + 0.2, 0.3, "0.30000000000000004"),
    ],
)
def test_a_value_beyond_its_limit_reads_beyond_it(value: float, limit: float, text: str) -> None:
    from curvtrack._numbers import beyond

    assert beyond(value, limit) == text
    assert float(text) != limit


@pytest.mark.parametrize(
    ("load", "key", "value"),
    [
        ("curvtrack.config:load_track_config", "source", 123),
        ("curvtrack.config:load_path_config", "source", None),
        ("curvtrack.sweep:load_study", "source", 1.5),
        ("curvtrack.sweep:run", "study", 42),
        ("curvtrack.tune:tune", "study", ["a.yaml"]),
    ],
)
def test_a_file_argument_that_is_no_path_is_named(load: str, key: str, value: object) -> None:
    """``Path(123)`` said only "expected str, bytes or os.PathLike object, not int"."""
    import importlib

    module, name = load.split(":")
    function = getattr(importlib.import_module(module), name)
    given = re.escape(repr(value))
    message = rf"^`{key}` must be a file's path \(a str or a Path\), but got {key}={given}\.$"
    with pytest.raises(TypeError, match=message):
        function(value)


@pytest.mark.parametrize(("key", "tail"), [("name", "x"), ("path.name", "ü")])
def test_a_name_is_at_most_200_bytes_the_file_systems_limit_less_a_margin(
    key: str, tail: str
) -> None:
    """A 300-character name was refused only when its folder was made: ``File name too
    long``, naming no key. 200 bytes pass; one character more (two bytes for ``ü``) do
    not, counted in UTF-8 as the file system counts them."""
    assert config_from_dict(apply_overrides(paper(), {key: "x" * 200})) is not None
    too_long = "x" * (201 - len(tail.encode())) + tail  # 201 bytes, 200 characters for ü
    config_error(
        apply_overrides(paper(), {key: too_long}),
        rf"^{re.escape(key)}: must be at most 200 bytes long \(it names folders and files\), "
        r"but got 201 bytes, starting 'x{20}'$",
    )
