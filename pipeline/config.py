"""The configuration: one schema, loaded from ``objecttracker.yml``, validated, overridable.

Every setting has a dotted key (``Tracker.Regime.SlowFps``), a type, a default and a
check.  The schema below is the single source of truth: the shipped
``objecttracker.yml`` holds exactly these keys (a test checks it), ``--set K=V`` may
override any of them, and ``docs/configuration.md`` documents each one.

Paths inside a config file resolve relative to that file, so a config can be moved
together with its models; paths given on the command line resolve relative to the
current directory, as a user typing them expects.
"""

from __future__ import annotations

import math
import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import yaml

from objecttracker.camera.sources import MAX_FPS, MIN_FPS
from objecttracker.core.assets import ASSET_PREFIX, resolve_asset
from objecttracker.core.errors import ConfigError, shown
from objecttracker.core.yamlcheck import check_yaml_depth
from objecttracker.network.backends import (BACKENDS, OPENCV_BACKENDS, OPENCV_TARGETS, PRECISIONS,
                                            BackendSettings)
from objecttracker.network.profiles import AUTO, resolved_thresholds
from objecttracker.network.registry import DetectorSettings
from objecttracker.pipeline.policies import PlanLimits
from objecttracker.pipeline.regime import regime_thresholds
from objecttracker.pipeline.schedulers import scheduler_help, scheduler_names, scheduler_spec
from objecttracker.pipeline.settings import Settings, from_values
from objecttracker.tracker.multi import (MAX_GAP, MAX_THREADS, MOTION_ONLY, TrackerSettings,
                                         tracker_bound)
from objecttracker.tracker.single import TRACKER_TYPES

TRACKER_LIBS = tuple(TRACKER_TYPES)  # the visual tracker libraries: opencv, dlib
MAX_BUFFER_SIZE = 256  # frames: 256 1080p frames are 1.6 GB
MAX_WORKERS = 16  # Network.Workers: each holds a detector of its own
MAX_COUNT = 2**31 - 1  # frame counts: fits every int32 of OpenCV and onnxruntime
MAX_RATE = 10_000.0  # frames per second of a measured capacity (regime, budget)
MAX_CONFIG_BYTES = 1 << 20  # a config file is a few KB; 1 MiB is surely not one
NAME_MAX = 255  # bytes in one path component (Linux file systems)
#: The multi-object tracker's own defaults: the ``Tracker.*`` keys it reads take them.
TRACKING = TrackerSettings()
#: The adaptive scheduler's own thresholds: the ``Tracker.Adaptive.*`` defaults.
PLANNING = PlanLimits()
PATH_MAX = 4096  # bytes in a whole path


@dataclass(frozen=True)
class Key:
    """One setting: its dotted name, accepted types, default, and a validity check."""

    name: str
    types: tuple[type, ...]
    default: Any
    help: str
    check: Callable[[Any], bool] | None = None
    expect: str | Callable[[], str] = ""  # what the check wants, for the error message
    nullable: bool = False
    path: bool = False  # resolve relative to the config file


def _input_side(value: int) -> bool:
    return 32 <= value <= 4096 and value % 32 == 0


def _fraction(value: float) -> bool:
    return 0.0 < value <= 1.0


def _or_auto(check: Callable[[Any], bool], expect: str) -> dict[str, Any]:
    """``check`` and ``expect`` of a key that takes a value ``check`` accepts, or the
    string ``auto``."""
    return {"check": lambda v: v == AUTO or (not isinstance(v, str) and check(v)),
            "expect": f"{expect}, or {AUTO}"}


def _range(low: float, high: float, *, open_low: bool = False,
           integer: bool = False) -> dict[str, Any]:
    """``check`` and ``expect`` of a key bounded to ``[low, high]`` (``(low, high]``)."""
    kind = "an integer" if integer else "a number"
    ends = [f"{x:g}" if isinstance(x, float) else str(x) for x in (low, high)]
    return {"check": lambda v: (v > low if open_low else v >= low) and v <= high,
            "expect": f"{kind} {'>' if open_low else '>='} {ends[0]} and <= {ends[1]}"}


def _tracker_range(name: str, *, auto: bool = False) -> dict[str, Any]:
    """``check`` and ``expect`` of a ``Tracker.*`` key: the :class:`TrackerSettings`
    field ``name``'s :class:`~objecttracker.tracker.multi.Bound` (its range is stated
    there, once); ``auto``: the string ``auto`` is accepted too."""
    bound = tracker_bound(name)
    if auto:
        return _or_auto(bound.holds, bound.expect)
    return {"check": bound.holds, "expect": bound.expect}


def _rate_or_auto() -> dict[str, Any]:
    """``check`` and ``expect`` of a regime threshold: an FPS or ``auto``."""
    rate = _range(0, MAX_RATE, open_low=True)
    return _or_auto(rate["check"], rate["expect"])


SCHEMA: tuple[Key, ...] = (
    Key("Source.Path", (str, int), "asset:PETS09-S2L1.avi",
        "video file, image folder, printf pattern (img/%06d.jpg), MOTChallenge sequence "
        "folder, camera device index, or stream URL; asset:NAME is a file in the asset "
        "cache", path=True),
    Key("Source.Fps", (int, float), None,
        "frame rate of the source, overriding what the file says (null: from the source)",
        **_range(MIN_FPS, MAX_FPS), nullable=True),
    Key("Source.MaxFrames", (int,), None,
        "stop after this many frames (null: the whole source)",
        **_range(1, MAX_COUNT, integer=True), nullable=True),
    Key("Source.Reconnect", (int, float), 0,
        "a stream that stops is opened again for up to this many seconds, its frames "
        "numbered on (0: the run ends)", **_range(0, 86_400)),
    Key("Source.BufferSize", (int,), 32,
        "most frames held between the camera and the tracker; the look-ahead and the "
        "result queue hold at most as many (bounds memory and delay)",
        lambda v: 2 <= v <= MAX_BUFFER_SIZE, f"an integer from 2 to {MAX_BUFFER_SIZE}"),
    Key("Network.Architecture", (str,), "auto",
        "detector decoder by registry name (yolox, nanodet, fastestdet, yolov5, yolov8, "
        "detections-file), or auto: chosen from the model's output shapes"),
    Key("Network.Model", (str,), "asset:yolox_nano.onnx",
        "ONNX model file; asset:NAME is a file in the asset cache", path=True),
    Key("Network.Backend", (str,), "onnxruntime", "inference backend",
        lambda v: v in BACKENDS, f"one of {', '.join(BACKENDS)}"),
    Key("Network.Precision", (str,), "f32",
        "inference arithmetic: f32, or bf16 with Backend openvino (bfloat16 units of "
        "recent x86 CPUs; scores move by up to ~1 %)",
        lambda v: v in PRECISIONS, f"one of {', '.join(PRECISIONS)}"),
    Key("Network.Workers", (int,), 0,
        "network threads, each detecting its own frame with its own detector; 0: auto "
        "(one per core, at most 4, in a batch run with every_frame and one input side; "
        "else 1)", **_range(0, MAX_WORKERS, integer=True)),
    Key("Network.Threads", (int,), 0,
        "onnxruntime inference threads; 0: auto (every core with the every_frame "
        "scheduler, one core fewer otherwise)", **_range(0, MAX_THREADS, integer=True)),
    Key("Network.SpinWait", (bool, str), "auto",
        "onnxruntime: inference threads busy-wait between runs; auto: only with the "
        "every_frame scheduler (elsewhere they would take the cores the other stages "
        "need), true or false", lambda v: v in (True, False, "auto"),
        "true, false or auto"),
    Key("Network.Providers", (list,), ["CPUExecutionProvider"],
        "onnxruntime execution providers in order of preference (CPU is always the last "
        "resort; an unavailable one is skipped with a warning)",
        lambda v: bool(v) and all(isinstance(x, str) and x.strip() for x in v),
        "a non-empty list of provider names"),
    Key("Network.OpencvBackend", (str,), "default", "OpenCV DNN backend (Backend: opencv)",
        lambda v: v.strip().lower() in OPENCV_BACKENDS, f"one of {', '.join(OPENCV_BACKENDS)}"),
    Key("Network.OpencvTarget", (str,), "cpu", "OpenCV DNN target (Backend: opencv)",
        lambda v: v.strip().lower() in OPENCV_TARGETS, f"one of {', '.join(OPENCV_TARGETS)}"),
    Key("Network.Dataset", (str,), "COCO", "label set the model was trained on"),
    Key("Network.Classes", (list,), ["person"],
        "class names to keep (empty list: every class)",
        lambda v: all(isinstance(x, str) for x in v), "a list of class names"),
    Key("Network.Confidence", (int, float, str), "auto",
        "minimum detection score; auto: the model's calibrated value "
        "(network/profiles.yml, else 0.3)", **_or_auto(_fraction, "a number in (0, 1]")),
    Key("Network.Nms", (int, float), 0.45, "IoU threshold of non-maximum suppression",
        _fraction, "a number in (0, 1]"),
    Key("Network.InputSize", (int, str), None,
        "network input side in pixels (null: the model's own, or the architecture's "
        "default for a dynamic-input model; auto: per detection, the largest of "
        "Network.InputSizes whose measured cost fits the frame budget)",
        lambda v: v == "auto" or (isinstance(v, int) and _input_side(v)),
        "a multiple of 32 from 32 to 4096, or auto", nullable=True),
    Key("Network.InputSizes", (list,), None,
        "the input sides Network.InputSize: auto chooses from (null: 3/4, 1 and 3/2 of "
        "the model's own, in multiples of 32)",
        lambda v: bool(v) and all(isinstance(x, int) and not isinstance(x, bool)
                                  and _input_side(x) for x in v),
        "a list of multiples of 32 from 32 to 4096", nullable=True),
    Key("Tracker.Lib", (str,), TRACKING.lib, "visual tracker library",
        lambda v: v.lower() in TRACKER_LIBS, f"one of {', '.join(TRACKER_LIBS)}"),
    Key("Tracker.Type", (str,), TRACKING.kind,
        "visual tracker: KCF, CSRT, MOSSE, MEDIANFLOW, MIL, TLD, BOOSTING (opencv); "
        "CORRELATION (dlib); NONE: motion model only"),
    Key("Tracker.PsrThreshold", (int, float), TRACKING.psr_threshold,
        "dlib peak-to-side-lobe ratio below which a track has failed",
        **_tracker_range("psr_threshold")),
    Key("Tracker.Scheduler", (str,), "interval",
        f"which frames the network detects on: {scheduler_help()}",
        lambda v: v in scheduler_names(), lambda: f"one of {', '.join(scheduler_names())}"),
    Key("Tracker.Interval", (int,), 4, "N for the interval scheduler",
        **_range(1, MAX_GAP, integer=True)),
    Key("Tracker.Adaptive.MaxInterval", (int,), 6,
        "adaptive scheduler: longest run of frames without a detection",
        **_range(1, MAX_GAP, integer=True)),
    Key("Tracker.Adaptive.BorderThreshold", (int, float), PLANNING.border_threshold,
        "adaptive: detect when the mean grey-level change in the border band (where new "
        "objects enter) since the last detection reaches this",
        **_range(0, 255, open_low=True)),
    Key("Tracker.Adaptive.OverlapIou", (int, float), PLANNING.overlap_iou,
        "adaptive: the IoU at which two tracks touch; detect as they meet and as they "
        "part", _fraction, "a number in (0, 1]"),
    Key("Tracker.Adaptive.MotionLimit", (int, float), PLANNING.motion_limit,
        "adaptive: detect before a track has moved this many box widths since its "
        "detection", **_range(0, 100, open_low=True)),
    Key("Tracker.Adaptive.UncertaintyLimit", (int, float), PLANNING.uncertainty_limit,
        "adaptive: detect before the motion model's uncertainty of a track's position "
        "reaches this many box widths", **_range(0, 100, open_low=True)),
    Key("Tracker.Adaptive.ConfirmInterval", (int,), PLANNING.confirm_interval,
        "adaptive: frames a new (tentative) track waits for the detection that confirms it",
        **_range(1, MAX_GAP, integer=True)),
    Key("Tracker.Adaptive.BorderFraction", (int, float), PLANNING.border_fraction,
        "adaptive: width of the border band as a fraction of the frame side",
        lambda v: 0 < v <= 0.5, "a number in (0, 0.5]"),
    Key("Tracker.TargetFps", (int, float), None,
        "throughput budget of a batch run (live runs use the source's rate): the "
        "adaptive scheduler spaces detections and Network.InputSize: auto sizes them "
        "so that the measured costs fit it (null: no budget)",
        **_range(0, MAX_RATE, open_low=True), nullable=True),
    Key("Tracker.Lookahead", (bool,), True,
        "hold the frames between two detections until the second one and interpolate "
        "the tracks detected at both ends (adds up to one detection interval of delay)"),
    Key("Tracker.RecoveryFrames", (int,), 8,
        "with Tracker.Lookahead: results also wait this many frames after a detection, "
        "so a track the detector misses for up to that long and finds again is filled "
        "in over the gap, and a new track is shown from its first detection (live runs "
        "wait only as long as Live.MaxLatency allows)", **_range(0, MAX_GAP, integer=True)),
    Key("Tracker.Appearance", (int, float), TRACKING.appearance_weight,
        "weight of the appearance cue (colour histograms of each box's halves) against "
        "overlap in association; 0 = overlap alone", **_tracker_range("appearance_weight")),
    Key("Tracker.ReidSimilarity", (int, float), TRACKING.reid_similarity,
        "re-identification: a lost track takes a detection nothing else matched when it "
        "is where the track's motion can have taken it and looks at least this similar "
        "(colour, 0..1) to it, clearly more than to any other lost track there; "
        "0 = off", **_tracker_range("reid_similarity")),
    Key("Tracker.IouThreshold", (int, float), TRACKING.iou_threshold,
        "minimum IoU for a detection to continue an existing track's ID",
        **_tracker_range("iou_threshold")),
    Key("Tracker.LowIouThreshold", (int, float), TRACKING.low_iou_threshold,
        "minimum IoU for a low-score detection (second pass) to continue a track",
        **_tracker_range("low_iou_threshold")),
    Key("Tracker.IouBuffer", (int, float), TRACKING.iou_buffer,
        "association compares boxes grown by this fraction of their size on each side "
        "(buffered IoU), for detections frames apart", **_tracker_range("iou_buffer")),
    Key("Tracker.HighScore", (int, float, str), "auto",
        "detections scoring at least this are matched first and may start tracks; lower "
        "ones (down to Network.Confidence) only continue confirmed tracks; auto: the "
        "model's calibrated value (network/profiles.yml, else 0.65)",
        **_tracker_range("high_score", auto=True)),
    Key("Tracker.MinHits", (int,), TRACKING.min_hits,
        "detections that confirm a new track before it is shown (the first key frame's "
        "and a Run now detection's are shown at once)", **_tracker_range("min_hits")),
    Key("Tracker.MaxAge", (int,), TRACKING.max_age,
        "frames a track may go unseen, neither detected nor followed by its visual "
        "tracker, before it is removed (a track its visual tracker holds lives on "
        "without detections; one a key frame missed is lost meanwhile: predicted, not "
        "shown, recoverable with its ID); at least the longest gap between detections "
        "(Interval, adaptive: MaxInterval) with Type NONE", **_tracker_range("max_age")),
    Key("Tracker.ScoreDecay", (int, float), TRACKING.score_decay,
        "factor per frame applied to a bridged track's last detection score",
        **_tracker_range("score_decay")),
    Key("Tracker.Workers", (int,), TRACKING.workers,
        "threads updating the visual trackers of different objects in parallel",
        **_tracker_range("workers")),
    Key("Tracker.Regime.Enabled", (bool, str), "auto",
        "slow/normal/fast regime control: auto (on for live sources and --realtime, off "
        "for batch runs over files), true or false",
        lambda v: v in (True, False, "auto"), "true, false or auto"),
    Key("Tracker.Regime.FpsBuffer", (int,), 3, "FPS samples averaged by the regime controller",
        **_range(1, 1000, integer=True)),
    Key("Tracker.Regime.SlowFps", (int, float, str), 10,
        "below this average FPS (capacity): slow regime; auto: below the source's rate "
        "(live; batch: Tracker.TargetFps; neither: 10)", **_rate_or_auto()),
    Key("Tracker.Regime.FastFps", (int, float, str), 25,
        "above this average FPS (capacity): fast regime; auto: above 1.25 times the "
        "source's rate (live; batch: Tracker.TargetFps; neither: 25)", **_rate_or_auto()),
    Key("Tracker.Regime.SlowCount", (int,), 3,
        "consecutive slow samples before the slow regime starts",
        **_range(1, 1000, integer=True)),
    Key("Tracker.Regime.SamplePeriod", (int, float), 0.5,
        "seconds between FPS samples", **_range(0, 3600, open_low=True)),
    Key("Live.MaxLatency", (int, float), 50,
        "live runs (camera, stream, --realtime): milliseconds from capture to result that "
        "waiting may add up to; spare capacity goes to more detections, and the "
        "look-ahead holds a frame only while it stays within this (0: it holds none)",
        **_range(0, 60_000)),
    Key("Logger.Status", (bool,), True, "write the output files"),
    Key("Logger.Path", (str,), "out", "output folder", path=True),
    Key("Logger.FrameFiles", (bool,), True, "write one YAML file per frame (frames/000001.yml)"),
    Key("GUI.Enabled", (bool,), True, "show the GUI when a display is available"),
    Key("Watchdog.Seconds", (int, float), 60,
        "stop with an error naming the stage and the frame when one stage has worked "
        "on one frame this long (waiting for input, a paused source or a stopped "
        "process does not count; 0: never)", **_range(0, 86_400)),
)

KEYS: dict[str, Key] = {key.name: key for key in SCHEMA}


def defaults() -> dict[str, Any]:
    """The default value of every key, by dotted name; relative default paths (``out``)
    resolve against the current folder, ``asset:NAME`` against the asset cache."""
    base = current_folder()
    return {key.name: resolve_path(key.default, base) if key.path else key.default
            for key in SCHEMA}


def current_folder() -> Path:
    """The current folder, which command-line and default paths resolve against.

    A shell can stay in a folder that was removed (``rmdir`` from elsewhere): then
    ``getcwd`` fails, and this is a :class:`ConfigError` saying so, not a
    ``FileNotFoundError`` from deep inside."""
    try:
        return Path.cwd()
    except FileNotFoundError:
        raise ConfigError("the current folder no longer exists (it was removed); cd to an "
                          "existing folder and run again") from None
    except OSError as exc:
        raise ConfigError(f"cannot read the current folder: {exc.strerror or exc}") from None


def _is_section(dotted: str) -> bool:
    return any(name.startswith(dotted + ".") for name in KEYS)


def _flatten(tree: Mapping[str, Any], prefix: str = "") -> Iterable[tuple[str, Any]]:
    for name, value in tree.items():
        dotted = f"{prefix}{name}"
        # A mapping is a section unless the schema has a key of that exact name.
        if isinstance(value, Mapping) and dotted not in KEYS:
            yield from _flatten(value, dotted + ".")
        elif value is None and _is_section(dotted):
            continue  # a section whose keys are all commented out: empty
        else:
            yield dotted, value


def flat_keys(tree: Mapping[str, Any]) -> dict[str, Any]:
    """The nested form (``Config.as_dict``, a config file) as dotted keys."""
    return dict(_flatten(tree))


def _nest(flat: Mapping[str, Any]) -> dict[str, Any]:
    tree: dict[str, Any] = {}
    for dotted, value in flat.items():
        node = tree
        *parents, leaf = dotted.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return tree


#: Keys earlier versions read, and what became of them (said instead of "unknown key").
RETIRED: dict[str, str] = {
    "Tracker.Adaptive.TargetFps": "renamed 'Tracker.TargetFps'",
    "Tracker.Adaptive.ChangeThreshold": "removed: the adaptive scheduler plans from the "
                                        "tracks (docs/architecture.md)",
}


def validate_value(name: str, value: Any, origin: str) -> Any:
    """Check ``value`` for key ``name``; return it (ints accepted where floats are)."""
    key = KEYS.get(name)
    if key is None:
        close = [k for k in KEYS if k.lower() == name.lower()]
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        if name in RETIRED:
            hint = f" ({RETIRED[name]})"
        raise ConfigError(f"{origin}: unknown key {shown(name)}{hint}")
    if value is None:
        if key.nullable:
            return None
        raise ConfigError(f"{origin}: '{name}' must not be empty")
    # bool is an int subclass in Python: never accept it for a numeric key.
    wrong_type = not isinstance(value, key.types) or (
        isinstance(value, bool) and bool not in key.types)
    if wrong_type:
        wanted = " or ".join(t.__name__ for t in key.types)
        raise ConfigError(
            f"{origin}: '{name}' must be {wanted}, got {type(value).__name__} {shown(value)}")
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{origin}: '{name}' must be a finite number, got {shown(value)}")
    if key.path and isinstance(value, str):
        _check_path(name, value, origin)
    if key.check is not None and not key.check(value):
        expect = key.expect() if callable(key.expect) else key.expect
        raise ConfigError(f"{origin}: '{name}' must be {expect}, got {shown(value)}")
    return value


def _check_path(name: str, value: str, origin: str) -> None:
    """Refuse a path no file system can hold: a NUL byte, an overlong component or path."""
    if "\0" in value:
        raise ConfigError(f"{origin}: '{name}' contains a NUL byte: {shown(value)}")
    if "://" in value:  # a stream URL: OpenCV's business, not a file name
        return
    encoded = os.fsencode(value)
    longest = max((len(part) for part in encoded.split(b"/")), default=0)
    if longest > NAME_MAX:
        raise ConfigError(f"{origin}: '{name}' has a path component of {longest} bytes "
                          f"(the file system allows {NAME_MAX}): {shown(value)}")
    if len(encoded) > PATH_MAX:
        raise ConfigError(f"{origin}: '{name}' is a path of {len(encoded)} bytes "
                          f"(the file system allows {PATH_MAX})")


class Config:
    """A validated configuration: dotted keys to values, plus where it came from."""

    def __init__(self, values: Mapping[str, Any], source: str = "<defaults>") -> None:
        self._values = dict(values)
        self.source = source
        #: The same values as typed sections: what the program reads.
        self.settings: Settings = from_values(self._values)

    def __getitem__(self, name: str) -> Any:
        return self._values[name]

    def with_overrides(self, overrides: Mapping[str, Any], origin: str = "--set") -> Config:
        """A copy with ``overrides`` applied (validated; relative paths kept as given)."""
        values = dict(self._values)
        for name, value in overrides.items():
            values[name] = validate_value(name, value, origin)
        return Config(values, self.source)

    def as_dict(self) -> dict[str, Any]:
        """The nested form, as written in ``objecttracker.yml`` (used in summaries)."""
        return _nest(self._values)

    def flat(self) -> dict[str, Any]:
        return dict(self._values)


#: The shipped configuration: package data beside the package's ``__init__``
#: (``objecttracker.py`` in a clone).  Its relative paths resolve against the current
#: folder, a user's config's against that file's folder.
DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "objecttracker.yml"


def is_device_index(text: str) -> bool:
    """Whether ``text`` is a camera device index: ASCII digits only (not '²', '٣')."""
    return text.isascii() and text.isdecimal()


def resolve_path(value: Any, base: Path) -> Any:
    """Resolve a relative file path against ``base`` and ``asset:NAME`` in the asset
    cache; leave device indices and URLs alone."""
    if isinstance(value, str) and value.startswith(ASSET_PREFIX):
        return resolve_asset(value)
    if not isinstance(value, str) or is_device_index(value) or "://" in value:
        return value
    path = Path(value).expanduser()
    return os.path.normpath(path if path.is_absolute() else (base / path))


def _read_config_text(path: Path) -> str:
    """The text of a config file: a regular UTF-8 file of at most ``MAX_CONFIG_BYTES``.

    The file is checked with ``os.stat`` before it is opened: opening a FIFO blocks
    until a writer comes, and a device such as ``/dev/zero`` never ends.
    """
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):
            kind = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file"
            raise ConfigError(f"config file {path} is {kind}")
        with open(path, encoding="utf-8") as handle:
            text = handle.read(MAX_CONFIG_BYTES + 1)
        if max(info.st_size, len(text)) > MAX_CONFIG_BYTES:
            raise ConfigError(f"config file {path} is larger than "
                              f"{MAX_CONFIG_BYTES // (1 << 20)} MiB (a config file has a few KB)")
        return text
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {path}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a UTF-8 text file") from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the name
        reason = getattr(exc, "strerror", None) or exc
        raise ConfigError(f"cannot read config file {path}: {reason}") from None


def load_yaml(text: str, origin: str) -> Any:
    """The one place config YAML is read (a config file, a ``--set`` value): depth and
    aliases checked on the parser's events (:func:`check_yaml_depth`), composed once,
    duplicate keys refused, then built with ``yaml.SafeLoader``'s constructors (what
    ``yaml.safe_load`` gives).  Raises :class:`ConfigError` naming ``origin``; a syntax
    error stays a ``yaml.YAMLError`` for the caller to word."""
    check_yaml_depth(text, origin, refuse_aliases=True)
    loader = yaml.SafeLoader(text)
    try:
        root = loader.get_single_node()
        _check_duplicate_keys(root, origin)
        return None if root is None else loader.construct_document(root)
    finally:
        loader.dispose()


def _check_duplicate_keys(root: yaml.Node | None, origin: str) -> None:
    """Refuse a key (or a whole section) given twice in one mapping: YAML would keep the
    last one and drop the first silently."""
    pending, seen = [root], set()
    while pending:
        node = pending.pop()
        if node is None or id(node) in seen:
            continue
        seen.add(id(node))
        if isinstance(node, yaml.MappingNode):
            first: dict[str, int] = {}
            for key, value in node.value:
                if isinstance(key, yaml.ScalarNode):
                    line = key.start_mark.line + 1
                    if key.value in first:
                        raise ConfigError(
                            f"{origin}: line {line}: duplicate key '{key.value[:60]}' "
                            f"(first given on line {first[key.value]})")
                    first[key.value] = line
                pending.append(value)
        elif isinstance(node, yaml.SequenceNode):
            pending.extend(node.value)


def load_config(path: str | Path | None) -> Config:
    """Load and validate a config file; ``None`` gives the defaults.

    Keys missing from the file take their defaults, so a user's file can hold only
    what it changes.  Raises :class:`ConfigError` naming the key and the file.
    """
    values = defaults()
    if path is None:
        return Config(values)
    path = Path(path)
    origin = str(path)
    text = _read_config_text(path)
    try:
        tree = load_yaml(text, origin)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise ConfigError(f"{origin}:{where}: YAML syntax error: {problem}") from None
    if tree is None:
        tree = {}
    if not isinstance(tree, Mapping):
        raise ConfigError(f"{origin}: expected a mapping of sections, got {type(tree).__name__}")
    shipped = path.resolve() == DEFAULT_CONFIG
    base = current_folder() if shipped else path.resolve().parent
    for name, value in _flatten(tree):
        value = validate_value(name, value, origin)
        if KEYS[name].path:
            value = resolve_path(value, base)
        values[name] = value
    return Config(values, origin)


def load_with_overrides(path: str | Path | None, settings: Iterable[str]) -> Config:
    """The config file ``path`` (``None``: the shipped one) with the command line's
    ``--set Section.Key=VALUE`` ``settings`` applied."""
    config = load_config(path if path is not None else DEFAULT_CONFIG)
    return config.with_overrides(dict(parse_override(item) for item in settings))


def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``Section.Key=value`` from the command line; the value is read as YAML."""
    name, sep, raw = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise ConfigError(f"--set: expected Section.Key=value, got {shown(text)}")
    if name in KEYS and KEYS[name].path:  # a path is taken literally, never as YAML
        raw = raw.strip()  # ('%06d.jpg', '*.jpg', '#1.avi' are not valid YAML scalars)
        if is_device_index(raw) and name == "Source.Path":  # a camera device index
            return name, int(raw)
        return name, (resolve_path(raw, current_folder()) if raw else None)
    try:
        value = load_yaml(raw, f"--set {name}") if raw.strip() else None
    except yaml.YAMLError:
        raise ConfigError(f"--set {name}: cannot parse value {shown(raw)}") from None
    return name, value


def tracker_settings(config: Config) -> TrackerSettings:
    """The multi-object tracker's settings in ``config`` (``Tracker.HighScore: auto``
    resolved for the configured model)."""
    tracker = config.settings.tracker
    return TrackerSettings(
        lib=tracker.lib, kind=tracker.type, iou_threshold=tracker.iou_threshold,
        low_iou_threshold=tracker.low_iou_threshold, iou_buffer=tracker.iou_buffer,
        high_score=score_thresholds(config)[1], min_hits=tracker.min_hits,
        max_age=tracker.max_age, psr_threshold=tracker.psr_threshold,
        score_decay=tracker.score_decay, workers=tracker.workers,
        appearance_weight=tracker.appearance, reid_similarity=tracker.reid_similarity)


def detector_settings(config: Config, *, input_size: int | None, threads: int,
                      spin_wait: bool) -> DetectorSettings:
    """The detector settings in ``config`` at one input side, with the run's resolved
    inference threads and spin-waiting (``Network.Confidence: auto`` resolved for the
    model)."""
    network = config.settings.network
    return DetectorSettings(
        network.model, network.architecture, confidence=score_thresholds(config)[0],
        nms=network.nms, input_size=input_size, classes=network.classes,
        dataset=network.dataset,
        backend=BackendSettings(
            network.backend, providers=network.providers, threads=threads,
            spin_wait=spin_wait, precision=network.precision,
            opencv_backend=network.opencv_backend, opencv_target=network.opencv_target))


def score_thresholds(config: Config) -> tuple[float, float]:
    """``(Network.Confidence, Tracker.HighScore)`` of ``config``, ``auto`` resolved for
    its model (:mod:`objecttracker.network.profiles`)."""
    network = config.settings.network
    return resolved_thresholds(network.confidence, config.settings.tracker.high_score,
                               network.model, network.architecture)


def check_run_settings(config: Config) -> None:
    """The checks across keys that a run needs (a file may set one key of a pair and
    ``--set`` the other, so they are made on the whole configuration)."""
    settings = config.settings
    regime = settings.tracker.regime
    if AUTO not in (regime.slow_fps, regime.fast_fps):  # else: once the rate is known
        try:
            regime_thresholds(regime.slow_fps, regime.fast_fps, None)
        except ValueError as exc:
            raise ConfigError(f"{config.source}: {exc}") from None
    # A visual tracker places a track on frames without detections, so MaxAge may be
    # shorter than the gap (a track it holds lives on; one it loses ends MaxAge frames
    # later, as asked).  The motion model alone places nothing: every track would end
    # before the next detection, and one that detection finds again would start anew.
    gap_key = scheduler_spec(settings).gap_key
    motion_only = settings.tracker.type.strip().upper() == MOTION_ONLY
    if motion_only and gap_key and settings.tracker.max_age < settings.value(gap_key):
        raise ConfigError(f"{config.source}: 'Tracker.MaxAge' ({settings.tracker.max_age}) "
                          f"must be at least '{gap_key}' ({settings.value(gap_key)}) with "
                          f"'Tracker.Type' {MOTION_ONLY}: only detections place its tracks, "
                          "so every track would be removed before the next detection")
