"""The configuration schema, the shipped objecttracker.yml, loading and --set overrides."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from objecttracker.core.assets import asset_dir
from objecttracker.pipeline.config import KEYS, SCHEMA, Config, ConfigError, defaults, load_config, \
    parse_override

REPO_ROOT = Path(__file__).resolve().parents[1]
SHIPPED = REPO_ROOT / "objecttracker.yml"
CONFIG_DOC = REPO_ROOT / "docs" / "configuration.md"


def flatten(tree: dict, prefix: str = "") -> dict:
    flat = {}
    for name, value in tree.items():
        if isinstance(value, dict):
            flat.update(flatten(value, f"{prefix}{name}."))
        else:
            flat[f"{prefix}{name}"] = value
    return flat


def write(tmp_path: Path, text: str, name: str = "my.yml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def load_error(tmp_path: Path, text: str) -> str:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    message = str(info.value)
    assert "\n" not in message, message
    assert str(path) in message, f"message does not name the file: {message}"
    return message


# -- the shipped file and the schema --------------------------------------------------

def test_schema_names_are_unique_and_dotted() -> None:
    names = [key.name for key in SCHEMA]
    assert len(names) == len(set(names))
    assert all(re.fullmatch(r"[A-Z][A-Za-z]*(\.[A-Z][A-Za-z]*)+", n) for n in names), names
    assert set(KEYS) == set(names)


def test_schema_defaults_pass_their_own_checks() -> None:
    from objecttracker.pipeline.config import validate_value

    for key in SCHEMA:
        assert validate_value(key.name, key.default, "<schema>") == key.default


def test_shipped_yml_has_exactly_the_schema_keys_and_defaults() -> None:
    tree = yaml.safe_load(SHIPPED.read_text(encoding="utf-8"))
    flat = flatten(tree)
    assert set(flat) == set(KEYS), (
        f"only in yml: {sorted(set(flat) - set(KEYS))}; "
        f"only in schema: {sorted(set(KEYS) - set(flat))}")
    for name, value in flat.items():
        default = KEYS[name].default
        assert value == default and type(value) is type(default), \
            f"{name}: yml has {value!r}, schema default is {default!r}"


def test_shipped_yml_states_every_default() -> None:
    """objecttracker.yml, loaded, gives the code's default for every key: the file a user
    reads is the configuration they get (asset: paths in the cache, ``out`` here)."""
    config = load_config(SHIPPED)
    assert config.source == str(SHIPPED)
    assert config.flat() == defaults()
    assert config["Network.Model"] == str(asset_dir() / "yolox_nano.onnx")


def test_every_key_is_documented() -> None:
    if not CONFIG_DOC.exists():
        pytest.skip(f"{CONFIG_DOC.relative_to(REPO_ROOT)} not written yet")
    text = CONFIG_DOC.read_text(encoding="utf-8")
    missing = [name for name in KEYS if name not in text]
    assert not missing, f"keys not mentioned in docs/configuration.md: {missing}"


# -- loading: errors -------------------------------------------------------------------

@pytest.mark.parametrize("text, extra, fragments", [
    # load_config: a key the schema does not have
    ("Tracker:\n  Typo: 1\n", [], ["Tracker.Typo"]),
    # valid keys, inconsistent together: refused by the pipeline before the run
    ("Tracker:\n  Regime:\n    SlowFps: 30\n", [],
     ["'Tracker.Regime.SlowFps' must be below 'Tracker.Regime.FastFps'"]),
    # --set: a value out of range
    ("", ["--set", "Tracker.Interval=0"], ["--set", "Tracker.Interval"]),
])
def test_config_errors_are_bad_input_of_the_command(tmp_path: Path, capsys, tud_campus: Path,
                                                     yolox_model: Path, text: str,
                                                     extra: list[str],
                                                     fragments: list[str]) -> None:
    """A config error, wherever it is found (reading the file, a ``--set``, the
    pipeline's cross-key checks), reaches the command's bad-input path: exit 2, one
    line on stderr naming where and what, no output folder.  Catches a
    :class:`ConfigError` that escapes as a crash (traceback, exit 1)."""
    import objecttracker

    config = write(tmp_path, text)
    out = tmp_path / "out"
    status = objecttracker.main([str(config), "--no-gui", "--source", str(tud_campus),
                                 "--output", str(out), "--set",
                                 f"Network.Model={yolox_model}", *extra])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 2 and len(lines) == 1, err
    assert lines[0].startswith("objecttracker: error: ") and "Traceback" not in err
    if not extra:
        assert str(config) in lines[0], lines[0]
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    assert not out.exists() or not any(out.iterdir())


def test_unknown_key_names_key_and_file(tmp_path: Path) -> None:
    message = load_error(tmp_path, "Tracker:\n  Typo: 1\n")
    assert "Tracker.Typo" in message


def test_unknown_nested_section_key(tmp_path: Path) -> None:
    message = load_error(tmp_path, "Tracker:\n  Regime:\n    Nope: 2\n")
    assert "Tracker.Regime.Nope" in message


def test_unknown_section(tmp_path: Path) -> None:
    message = load_error(tmp_path, "Camera:\n  Path: x.avi\n")
    assert "Camera.Path" in message


def test_a_retired_key_says_what_became_of_it(tmp_path: Path) -> None:
    message = load_error(tmp_path, "Tracker:\n  Adaptive:\n    TargetFps: 20\n")
    assert "Tracker.Adaptive.TargetFps" in message and "renamed 'Tracker.TargetFps'" in message
    message = load_error(tmp_path, "Tracker:\n  Adaptive:\n    ChangeThreshold: 6\n")
    assert "removed" in message


def test_wrong_case_key_suggests_the_right_one(tmp_path: Path) -> None:
    message = load_error(tmp_path, "tracker:\n  interval: 3\n")
    assert "tracker.interval" in message and "Tracker.Interval" in message


@pytest.mark.parametrize("text, key", [
    ("Tracker:\n  Interval: four\n", "Tracker.Interval"),   # string for an int
    ("Tracker:\n  Interval: 2.5\n", "Tracker.Interval"),    # float for an int
    ("Network:\n  Confidence: true\n", "Network.Confidence"),  # bool for a number
    ("Source:\n  BufferSize: yes\n", "Source.BufferSize"),  # YAML 1.1 bool for an int
    ("Network:\n  Classes: person\n", "Network.Classes"),   # str for a list
    ("Logger:\n  Status: 1\n", "Logger.Status"),            # int for a bool
    ("Network:\n  Model: 5\n", "Network.Model"),            # int for a path string
])
def test_wrong_type(tmp_path: Path, text: str, key: str) -> None:
    message = load_error(tmp_path, text)
    assert key in message


@pytest.mark.parametrize("text, key", [
    ("Network:\n  Confidence: 1.5\n", "Network.Confidence"),
    ("Network:\n  Confidence: 0\n", "Network.Confidence"),
    ("Network:\n  Nms: .nan\n", "Network.Nms"),
    ("Source:\n  BufferSize: 1\n", "Source.BufferSize"),
    ("Source:\n  Fps: .inf\n", "Source.Fps"),
    ("Source:\n  Fps: -5\n", "Source.Fps"),
    ("Source:\n  MaxFrames: 0\n", "Source.MaxFrames"),
    ("Tracker:\n  Scheduler: sometimes\n", "Tracker.Scheduler"),
    ("Tracker:\n  Interval: 0\n", "Tracker.Interval"),
    ("Tracker:\n  MaxAge: -1\n", "Tracker.MaxAge"),
    ("Tracker:\n  Lib: torch\n", "Tracker.Lib"),
    ("Tracker:\n  Regime:\n    Enabled: maybe\n", "Tracker.Regime.Enabled"),
    ("Network:\n  InputSize: 100\n", "Network.InputSize"),
    ("Network:\n  Backend: tensorrt\n", "Network.Backend"),
    ("Tracker:\n  Interval: null\n", "Tracker.Interval"),  # not nullable
])
def test_impossible_value(tmp_path: Path, text: str, key: str) -> None:
    message = load_error(tmp_path, text)
    assert key in message


def test_yaml_syntax_error_is_one_line_naming_the_file(tmp_path: Path) -> None:
    message = load_error(tmp_path, "Tracker:\n  Type: [KCF\n  Interval: 4\n")
    assert "YAML" in message and "line" in message


def test_bad_indentation_is_a_syntax_error(tmp_path: Path) -> None:
    message = load_error(tmp_path, "Tracker:\n  Type: KCF\n Interval: 4\n")
    assert "YAML" in message


def test_top_level_not_a_mapping(tmp_path: Path) -> None:
    message = load_error(tmp_path, "- Tracker\n- Network\n")
    assert "mapping" in message


def test_missing_config_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.yml")


def test_config_path_is_a_directory(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=re.escape(str(tmp_path))):
        load_config(tmp_path)


def test_binary_config_file(tmp_path: Path) -> None:
    path = tmp_path / "binary.yml"
    path.write_bytes(b"\xff\xfe\x00garbage\x80")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(path) in str(info.value)


# -- loading: defaults and partial files -------------------------------------------------

def documented_defaults() -> dict[str, str]:
    """``key -> default`` as docs/configuration.md's tables print them (the text inside
    the backticks of each row's *default* column)."""
    found: dict[str, str] = {}
    columns: list[str] | None = None
    for line in CONFIG_DOC.read_text(encoding="utf-8").splitlines():
        if not line.startswith("|"):
            columns = None
            continue
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if columns is None:
            columns = cells
            continue
        if "key" not in columns or "default" not in columns or set(cells[0]) <= {"-", " "}:
            continue
        key = cells[columns.index("key")].strip("`")
        default = cells[columns.index("default")]
        assert key not in found, f"{key} documented twice"
        assert default.startswith("`") and default.endswith("`"), (key, default)
        found[key] = default[1:-1]
    return found


def test_documented_defaults_are_the_shipped_files_values() -> None:
    """Every key's default in docs/configuration.md, read as YAML, is the value the
    shipped objecttracker.yml gives it (type included: ``7.0`` is not ``7``), and the
    docs document exactly the shipped keys.  Catches a default changed in the shipped
    file (or the schema, which the shipped file must equal) but not in the docs."""
    if not CONFIG_DOC.exists():
        pytest.skip(f"{CONFIG_DOC.relative_to(REPO_ROOT)} not written yet")
    shipped = flatten(yaml.safe_load(SHIPPED.read_text(encoding="utf-8")))
    documented = documented_defaults()
    assert set(documented) == set(shipped), (
        f"only in the docs: {sorted(set(documented) - set(shipped))}; "
        f"only in objecttracker.yml: {sorted(set(shipped) - set(documented))}")
    for key, text in documented.items():
        value = yaml.safe_load(text)
        assert value == shipped[key] and type(value) is type(shipped[key]), \
            f"{key}: docs say {text!r}, objecttracker.yml has {shipped[key]!r}"


def test_defaults_reach_the_detector_and_the_scheduler(tud_campus: Path,
                                                       yolox_model: Path) -> None:
    """A run configured by ``load_config(None)`` (only source and model set) uses the
    documented defaults: key frames every ``Tracker.Interval: 4`` frames (1, 5, 9), and
    the detector keeps only ``Network.Classes: [person]`` at ``Network.Confidence: 0.3``
    or more (on these frames YOLOX-nano also finds benches, bags and people below 0.3).
    Catches a default that does not reach its component."""
    from objecttracker.network.base import Detector
    from objecttracker.pipeline.runner import Pipeline, build_detector

    class Recording(Detector):
        def __init__(self, inner: Detector) -> None:
            self.inner, self.found = inner, []

        def detect(self, frame, frame_index=None):
            detections = self.inner.detect(frame, frame_index)
            if frame_index:  # not the probe on a blank frame
                self.found += detections
            return detections

        def close(self) -> None:
            self.inner.close()

    config = load_config(None).with_overrides(
        {"Source.Path": str(tud_campus), "Network.Model": str(yolox_model),
         "Source.MaxFrames": 12}, origin="test")
    detector = Recording(build_detector(config))
    results: list = []
    Pipeline(config, detector=detector).run([results.append])
    assert [r.index for r in results] == list(range(1, 13))
    assert [r.index for r in results if r.source == "network"] == [1, 5, 9]
    assert len(detector.found) > 10
    assert {d.label for d in detector.found} == {"person"}
    assert min(d.score for d in detector.found) >= 0.3


@pytest.mark.parametrize("text", ["", "\n", "# only a comment\n", "---\n"])
def test_empty_file_gives_defaults(tmp_path: Path, text: str) -> None:
    config = load_config(write(tmp_path, text))
    for key in SCHEMA:
        if not key.path:
            assert config[key.name] == key.default, key.name


def test_one_section_keeps_other_defaults(tmp_path: Path) -> None:
    config = load_config(write(tmp_path, "Tracker:\n  Type: KCF\n  Interval: 8\n"))
    assert config["Tracker.Type"] == "KCF"
    assert config["Tracker.Interval"] == 8
    for key in SCHEMA:
        if key.name not in ("Tracker.Type", "Tracker.Interval") and not key.path:
            assert config[key.name] == key.default, key.name


def test_int_accepted_for_float_key(tmp_path: Path) -> None:
    config = load_config(write(tmp_path, "Network:\n  Confidence: 1\nSource:\n  Fps: 25\n"))
    assert config["Network.Confidence"] == 1
    assert config["Source.Fps"] == 25


def test_nullable_keys_accept_null(tmp_path: Path) -> None:
    config = load_config(write(tmp_path, "Source:\n  Fps: null\n  MaxFrames: ~\n"))
    assert config["Source.Fps"] is None and config["Source.MaxFrames"] is None


def test_as_dict_round_trips_to_the_nested_form() -> None:
    config = load_config(SHIPPED)
    assert flatten(config.as_dict()) == config.flat()


# -- paths --------------------------------------------------------------------------------

def test_relative_paths_resolve_against_the_config_folder(tmp_path: Path) -> None:
    folder = tmp_path / "conf"
    folder.mkdir()
    path = write(folder, "Source:\n  Path: videos/a.avi\nNetwork:\n  Model: ../m/x.onnx\n"
                         "Logger:\n  Path: out\n")
    config = load_config(path)
    assert Path(config["Source.Path"]) == folder / "videos" / "a.avi"
    assert Path(config["Network.Model"]).resolve() == (tmp_path / "m" / "x.onnx").resolve()
    assert Path(config["Logger.Path"]) == folder / "out"


def test_relative_config_path_resolves_against_its_folder_not_the_cwd(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "conf").mkdir()
    write(tmp_path / "conf", "Logger:\n  Path: results\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    config = load_config(Path("..") / "conf" / "my.yml")
    assert Path(config["Logger.Path"]).resolve() == tmp_path / "conf" / "results"


def test_absolute_paths_kept(tmp_path: Path) -> None:
    config = load_config(write(tmp_path, "Network:\n  Model: /models/x.onnx\n"))
    assert config["Network.Model"] == "/models/x.onnx"


@pytest.mark.parametrize("text, expected", [
    ("Source:\n  Path: 0\n", 0),
    ("Source:\n  Path: 2\n", 2),
    ("Source:\n  Path: '1'\n", "1"),
    ("Source:\n  Path: rtsp://cam.local:554/stream\n", "rtsp://cam.local:554/stream"),
    ("Source:\n  Path: http://host/video.mjpg\n", "http://host/video.mjpg"),
])
def test_devices_and_urls_left_alone(tmp_path: Path, text: str, expected) -> None:
    value = load_config(write(tmp_path, text))["Source.Path"]
    assert value == expected and type(value) is type(expected)


def test_pattern_path_resolves(tmp_path: Path) -> None:
    config = load_config(write(tmp_path, "Source:\n  Path: img1/%06d.jpg\n"))
    assert config["Source.Path"] == str(tmp_path / "img1" / "%06d.jpg")


# -- --set overrides ------------------------------------------------------------------------

@pytest.mark.parametrize("text, name, value", [
    ("Tracker.Interval=8", "Tracker.Interval", 8),
    ("Network.Classes=[person, car]", "Network.Classes", ["person", "car"]),
    ("Network.Classes=[]", "Network.Classes", []),
    ("Tracker.Regime.Enabled=true", "Tracker.Regime.Enabled", True),
    ("Tracker.Regime.Enabled=auto", "Tracker.Regime.Enabled", "auto"),
    ("Network.Confidence=0.5", "Network.Confidence", 0.5),
    ("Source.Fps=null", "Source.Fps", None),
    ("Source.MaxFrames=", "Source.MaxFrames", None),
    ("Tracker.Type=KCF", "Tracker.Type", "KCF"),
    (" Tracker.Type = CSRT ", "Tracker.Type", "CSRT"),
])
def test_parse_override_reads_yaml(text: str, name: str, value) -> None:
    parsed = parse_override(text)
    assert parsed == (name, value) and type(parsed[1]) is type(value)


def test_path_override_resolves_against_cwd(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert parse_override("Network.Model=models/x.onnx") == (
        "Network.Model", str(tmp_path / "models" / "x.onnx"))
    assert parse_override("Logger.Path=out") == ("Logger.Path", str(tmp_path / "out"))
    assert parse_override("Source.Path=/abs/v.avi") == ("Source.Path", "/abs/v.avi")


def test_path_override_keeps_devices_and_urls() -> None:
    assert parse_override("Source.Path=0") == ("Source.Path", 0)
    assert parse_override("Source.Path=rtsp://h/s") == ("Source.Path", "rtsp://h/s")


@pytest.mark.parametrize("raw", ["%06d.jpg", "*.jpg", "#1.avi", "@cam.avi", "a: b.avi",
                                 "[1].avi", "clip 1.avi"])
def test_path_override_is_literal_not_yaml(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, raw: str) -> None:
    monkeypatch.chdir(tmp_path)
    assert parse_override(f"Source.Path={raw}") == ("Source.Path", str(tmp_path / raw))


def test_with_overrides_validates_and_copies() -> None:
    base = load_config(None)
    config = base.with_overrides(dict([parse_override("Tracker.Interval=8")]))
    assert config["Tracker.Interval"] == 8
    assert base["Tracker.Interval"] == KEYS["Tracker.Interval"].default
    assert isinstance(config, Config)


@pytest.mark.parametrize("text, fragment", [
    ("Nope.Key=1", "Nope.Key"),
    ("Tracker.Typo=1", "Tracker.Typo"),
    ("Tracker.Interval=abc", "Tracker.Interval"),
    ("Tracker.Interval=true", "Tracker.Interval"),
    ("Tracker.Interval=0", "Tracker.Interval"),
    ("Network.Confidence=1.5", "Network.Confidence"),
    ("Tracker.Scheduler=sometimes", "Tracker.Scheduler"),
    ("Source.BufferSize=1", "Source.BufferSize"),
    ("Source.BufferSize=257", "Source.BufferSize"),  # the memory bound's cap
    ("Live.MaxLatency=-5", "Live.MaxLatency"),
])
def test_bad_override_is_config_error(text: str, fragment: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_config(None).with_overrides(dict([parse_override(text)]))
    message = str(info.value)
    assert fragment in message and "--set" in message and "\n" not in message


@pytest.mark.parametrize("text", ["nonsense", "=5", "", "Tracker.Interval"])
def test_malformed_override(text: str) -> None:
    with pytest.raises(ConfigError, match="Section.Key=value"):
        parse_override(text)


def test_unparseable_override_value() -> None:
    with pytest.raises(ConfigError, match="Network.Classes"):
        parse_override("Network.Classes=[person")


# -- bounds, paths and YAML structure (issue 15) ------------------------------------------

NUMERIC = [key for key in SCHEMA if (int in key.types or float in key.types) and not key.path]


@pytest.mark.parametrize("key", NUMERIC, ids=lambda key: key.name)
@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf"), 1e308, 10**12])
def test_every_numeric_key_is_finite_and_bounded(key, value) -> None:
    from objecttracker.pipeline.config import validate_value

    with pytest.raises(ConfigError, match=re.escape(f"'{key.name}'")):
        validate_value(key.name, value, "<test>")


PATH_KEYS = [key.name for key in SCHEMA if key.path]


def test_logger_path_is_a_path_key() -> None:
    assert {"Source.Path", "Network.Model", "Logger.Path"} <= set(PATH_KEYS)


@pytest.mark.parametrize("name", PATH_KEYS)
@pytest.mark.parametrize("value, fragment", [
    ("a\0b", "NUL byte"), ("x" * 256, "256 bytes"), ("d/" * 2100, "4200 bytes")])
def test_every_path_key_refuses_impossible_paths(name: str, value: str, fragment: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(fragment)) as info:
        Config(defaults()).with_overrides({name: value})
    assert name in str(info.value) and "\n" not in str(info.value)


def test_commented_out_sections_are_empty(tmp_path: Path) -> None:
    config = load_config(write(tmp_path, "Tracker:\n  # Type: KCF\n  Regime:\n    # x\n"))
    assert config.flat() == {**defaults(), **{k: v for k, v in config.flat().items()
                                              if KEYS[k].path}}


def test_a_key_that_is_not_a_section_still_must_not_be_empty(tmp_path: Path) -> None:
    assert "Tracker.Type" in load_error(tmp_path, "Tracker:\n  Type:\n")


@pytest.mark.parametrize("text, fragment", [
    ("Tracker:\n  Type: KCF\n  Type: MOSSE\n", "line 3: duplicate key 'Type' (first given on line 2)"),
    ("Tracker:\n  Regime:\n    SlowFps: 5\n    SlowFps: 6\n", "line 4: duplicate key 'SlowFps'"),
    ("Source: {}\nSource: {}\n", "line 2: duplicate key 'Source'"),
    ("A: " + "[" * 33 + "]" * 33 + "\n", "nested deeper than 32 levels"),
])
def test_yaml_structure_errors(tmp_path: Path, text: str, fragment: str) -> None:
    assert fragment in load_error(tmp_path, text)


def test_deep_set_value_is_refused_without_recursion() -> None:
    with pytest.raises(ConfigError, match="--set Network.Classes: line 1: YAML nested deeper"):
        parse_override("Network.Classes=" + "[" * 100_000 + "]" * 100_000)


def test_non_ascii_digits_are_a_path_not_a_device() -> None:
    name, value = parse_override("Source.Path=٣")
    assert isinstance(value, str) and value.endswith("٣")
    assert parse_override("Source.Path=3") == ("Source.Path", 3)


def test_the_typed_sections_hold_exactly_the_schema_s_keys() -> None:
    """Every key of the schema is one field of :class:`Settings` and the other way
    round, and a config's settings are its values."""
    from objecttracker.pipeline.settings import key_names

    assert sorted(key_names()) == sorted(KEYS)
    config = load_config(None).with_overrides({"Tracker.Adaptive.MaxInterval": 9,
                                               "Network.Classes": ["person", "car"],
                                               "GUI.Enabled": False})
    for name in KEYS:
        value = config[name]
        assert config.settings.value(name) == (tuple(value) if isinstance(value, list)
                                               else value), name
    assert config.settings.tracker.adaptive.max_interval == 9
    assert config.settings.network.classes == ("person", "car")


def test_the_library_tracker_s_defaults_are_the_config_s() -> None:
    """``Tracker()`` tracks as a run with the shipped configuration does."""
    from objecttracker.pipeline.config import tracker_settings
    from objecttracker.tracker.multi import TrackerSettings

    shipped = tracker_settings(load_config(None).with_overrides(
        {"Tracker.HighScore": TrackerSettings().high_score}))
    assert shipped == TrackerSettings()


# -- Tracker.MaxAge against the longest gap (check_run_settings) ------------------------------

@pytest.mark.parametrize("kind", ["MEDIANFLOW", "KCF", "CORRELATION"])
def test_max_age_under_the_gap_is_accepted_with_a_visual_tracker(kind: str) -> None:
    """A visual tracker places a track on the frames between detections (MaxAge counts
    frames neither it nor the detector placed the track), so a detection every 100000
    frames and MaxAge 30 is a valid run: detection once, then the visual trackers."""
    from objecttracker.pipeline.config import check_run_settings

    lib = "dlib" if kind == "CORRELATION" else "opencv"
    for scheduler, gap_key in (("interval", "Tracker.Interval"),
                               ("adaptive", "Tracker.Adaptive.MaxInterval")):
        check_run_settings(load_config(None).with_overrides({
            "Tracker.Lib": lib, "Tracker.Type": kind, "Tracker.Scheduler": scheduler,
            gap_key: 100000, "Tracker.MaxAge": 30}))


@pytest.mark.parametrize("scheduler, gap_key", [("interval", "Tracker.Interval"),
                                                ("adaptive", "Tracker.Adaptive.MaxInterval")])
@pytest.mark.parametrize("spelling", ["NONE", "none"])
def test_max_age_under_the_gap_is_refused_for_the_motion_model_alone(
        scheduler: str, gap_key: str, spelling: str) -> None:
    """With Tracker.Type NONE only detections place a track: MaxAge under the longest
    gap would remove every track before the next detection.  One line naming both keys
    and the type; MaxAge equal to the gap is accepted."""
    from objecttracker.pipeline.config import check_run_settings

    base = load_config(None).with_overrides({"Tracker.Type": spelling,
                                             "Tracker.Scheduler": scheduler})
    with pytest.raises(ConfigError) as info:
        check_run_settings(base.with_overrides({gap_key: 100000, "Tracker.MaxAge": 30}))
    message = str(info.value)
    assert "\n" not in message
    for fragment in ("'Tracker.MaxAge' (30)", f"'{gap_key}' (100000)", "'Tracker.Type' NONE"):
        assert fragment in message, message
    check_run_settings(base.with_overrides({gap_key: 30, "Tracker.MaxAge": 30}))


def test_a_run_detecting_once_with_max_age_30_carries_its_tracks(tmp_path: Path,
                                                                  tud_campus: Path,
                                                                  yolox_model: Path) -> None:
    """``--set Tracker.Interval=100000 --set Tracker.MaxAge=30`` headless on 40 frames of
    TUD-Campus: accepted, one detection (frame 1), and MEDIANFLOW carries tracks of that
    detection past frame 31, where MaxAge would have ended them without it."""
    import subprocess
    import sys

    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, str(REPO_ROOT / "objecttracker.py"), "--no-gui", "--source",
         str(tud_campus), "--output", str(out), "--set", f"Network.Model={yolox_model}",
         "--set", "Tracker.Interval=100000", "--set", "Tracker.MaxAge=30",
         "--set", "Source.MaxFrames=40"], cwd=REPO_ROOT, capture_output=True, text=True,
        timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = yaml.safe_load((out / "summary.yml").read_text())
    assert summary["frames_out"] == 40 and summary["detections_run"] == 1
    rows = [line.split(",") for line in (out / "results.txt").read_text().splitlines()]
    first = {row[1] for row in rows if row[0] == "1"}
    late = {row[1] for row in rows if int(row[0]) > 31}
    assert first and late and late <= first, (first, late)
