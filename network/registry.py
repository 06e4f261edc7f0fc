"""Detector architectures by name, and the one factory the pipeline uses to build them.

Architectures register themselves with :func:`register`; the configuration names one
(``Network.Architecture: yolox``) or asks for ``auto``, and :func:`create_detector`
turns the user's settings into a ready :class:`~objecttracker.network.base.Detector`, reporting
every user mistake (unknown name, missing or unreadable model, a model whose outputs
do not fit the architecture, unknown class) as a one-line :class:`UserError`.

Two kinds of classes can be registered:

* ONNX decoders, subclasses of :class:`objecttracker.network.common.NetworkDetector`: the factory
  opens the model on the configured backend (:func:`objecttracker.network.backends.open_backend`),
  matches the output shapes to the decoder's layout (:mod:`objecttracker.network.layouts`; with
  ``auto`` the layout picks the decoder) and builds ``cls(backend, match, labels=,
  class_filter=, confidence=, nms=)``.
* any other :class:`~objecttracker.network.base.Detector` (e.g. the detections-file replayer), built
  as ``cls(model_path, *, labels, class_filter, confidence, nms)``; it may list the
  backends it accepts in a ``backends`` attribute.
"""

from __future__ import annotations

import importlib
import os
import stat
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, TypeVar

from objecttracker.core.assets import missing_asset_hint
from objecttracker.core.errors import UserError, shown
from objecttracker.network.backends import (BACKENDS, DEFAULT_INPUT_SIZE, BackendSettings,
                                            InferenceBackend, open_backend)
from objecttracker.network.base import Detector
from objecttracker.network.labels import load_labels, resolve_class_filter

if TYPE_CHECKING:
    from objecttracker.network.layouts import LayoutMatch

AUTO = "auto"

_REGISTRY: dict[str, type[Detector]] = {}

# Modules that register the built-in architectures; imported on first use so that
# `import objecttracker.network.registry` stays cheap and there is no import cycle.
_BUILTIN_MODULES: tuple[str, ...] = tuple(
    f"objecttracker.network.{name}"
    for name in ("yolox", "nanodet", "fastestdet", "yolo_generic", "detections_file"))
_builtins_loaded = False

D = TypeVar("D", bound=type[Detector])


def register(name: str) -> Callable[[D], D]:
    """Class decorator: make a :class:`Detector` subclass available under ``name``.

    See the module docstring for how :func:`create_detector` constructs it.
    """
    key = name.strip().lower()

    def decorator(cls: D) -> D:
        existing = _REGISTRY.get(key)
        if existing is not None and existing is not cls:
            raise ValueError(f"detector architecture '{key}' registered twice")
        _REGISTRY[key] = cls
        return cls

    return decorator


def _load_builtins() -> None:
    global _builtins_loaded
    if not _builtins_loaded:
        for module in _BUILTIN_MODULES:
            try:
                importlib.import_module(module)
            except ModuleNotFoundError as exc:  # an optional module not in this tree
                if exc.name != module:
                    raise
        _builtins_loaded = True


def available() -> list[str]:
    """Registered architecture names, sorted."""
    _load_builtins()
    return sorted(_REGISTRY)


@dataclass(frozen=True)
class DetectorSettings:
    """What :func:`create_detector` builds: the ``Network.*`` keys, resolved.

    ``confidence`` is the minimum score kept, ``nms`` the IoU threshold of class-aware
    NMS, ``input_size`` the network side to run at (``None``: the model's own, or the
    architecture's default for a dynamic-input model), ``classes`` the class names to
    keep (empty: all) from ``dataset``'s label list; ``backend`` the inference runtime.
    """

    model: str | Path
    architecture: str = AUTO
    confidence: float = 0.3
    nms: float = 0.45
    input_size: int | None = None
    classes: tuple[str, ...] = ()
    dataset: str = "COCO"
    backend: BackendSettings = BackendSettings()

    @classmethod
    def of(cls, model: str | Path, architecture: str = AUTO, **values: Any) -> DetectorSettings:
        """Settings from flat keywords: this class's fields and :class:`BackendSettings`'
        (``backend`` is the backend's name), as a script or a test writes them."""
        own = {f.name for f in fields(cls)} - {"backend"}
        unknown = set(values) - own - {"backend"} - {f.name for f in fields(BackendSettings)}
        if unknown:
            raise TypeError(f"unknown detector settings: {', '.join(sorted(unknown))}")
        backend = {k: v for k, v in values.items() if k not in own}
        if "backend" in values:
            backend["name"] = backend.pop("backend")
        if "providers" in backend:
            backend["providers"] = tuple(backend["providers"])
        mine = {k: v for k, v in values.items() if k in own}
        if "classes" in mine:
            mine["classes"] = tuple(mine["classes"])
        return cls(model, architecture, **mine, backend=BackendSettings(**backend))


def model_file(model: str | Path) -> Path:
    """``model`` as the path of a regular file, or the :class:`UserError` that says why
    not: missing, a folder, or not a regular file.  Checked with ``stat`` before anything
    opens the path: opening a FIFO waits for a writer and ``/dev/zero`` never ends."""
    path = Path(model).expanduser()
    try:
        info = os.stat(path)
    except (FileNotFoundError, NotADirectoryError):
        raise UserError(f"model not found: {path}{missing_asset_hint(path)}") from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the name
        raise UserError(f"cannot read model {path}: "
                        f"{getattr(exc, 'strerror', None) or exc}") from None
    if not stat.S_ISREG(info.st_mode):
        kind = "a folder, " if stat.S_ISDIR(info.st_mode) else ""
        raise UserError(f"model {path} is {kind}not a regular file")
    return path


@dataclass(frozen=True)
class CheckedSettings:
    """Detector settings found usable without loading the model: the decoder class
    (``None``: auto), the model file, the dataset's labels and the class filter."""

    cls: type[Detector] | None
    decoder: bool
    path: Path
    labels: list[str]
    class_filter: set[int] | None


def check_detector_settings(settings: DetectorSettings) -> CheckedSettings:
    """What :func:`create_detector` checks before it loads the model (architecture,
    backend, thresholds, the model file, the class names), cheap enough to run before
    a running detector is replaced.  Raises :class:`UserError`."""
    from objecttracker.network.common import NetworkDetector

    names = available()  # imports the registered architectures
    architecture, backend = settings.architecture, settings.backend.name
    confidence, nms, input_size = settings.confidence, settings.nms, settings.input_size
    key = architecture.strip().lower()
    cls = _REGISTRY.get(key)
    if cls is None and key != AUTO:
        raise UserError(
            f"unknown detector architecture {shown(architecture)}; valid: "
            f"{', '.join([AUTO] + names)}"
        )
    decoder = cls is None or issubclass(cls, NetworkDetector)
    if decoder:
        backends: tuple[str, ...] = BACKENDS
    else:
        backends = tuple(getattr(cls, "backends", ("onnxruntime",)))
    if backend not in backends:
        raise UserError(
            f"backend '{backend}' is not supported by {architecture}; valid: {', '.join(backends)}"
        )
    if not 0.0 <= confidence <= 1.0:
        raise UserError(f"confidence must be between 0 and 1, got {confidence}")
    if not 0.0 <= nms <= 1.0:
        raise UserError(f"nms threshold must be between 0 and 1, got {nms}")
    if input_size is not None and input_size <= 0:
        raise UserError(f"input size must be positive, got {input_size}")
    if settings.backend.threads < 0:
        raise UserError(f"threads must be 0 (default) or positive, got "
                        f"{settings.backend.threads}")
    path = model_file(settings.model)
    labels = load_labels(settings.dataset)
    class_filter = resolve_class_filter(labels, list(settings.classes),
                                        settings.dataset.strip().upper())
    return CheckedSettings(cls, decoder, path, labels, class_filter)


def create_detector(settings: DetectorSettings) -> Detector:
    """Build the detector ``settings`` describe (``architecture``: a registered name or
    ``auto``).  Raises :class:`UserError` for anything the user can fix.
    """
    checked = check_detector_settings(settings)
    if not checked.decoder:
        # Registered classes take the settings as keywords (see the module docstring).
        factory: Callable[..., Detector] = checked.cls  # type: ignore[assignment]
        return factory(
            checked.path,
            labels=checked.labels,
            class_filter=checked.class_filter,
            confidence=settings.confidence,
            nms=settings.nms,
        )
    return _create_decoder(checked.cls, checked.path, settings, checked.labels,
                           checked.class_filter)


def _create_decoder(cls: type[Detector] | None, path: Path, settings: DetectorSettings,
                    labels: list[str], class_filter: set[int] | None) -> Detector:
    """Open ``path`` on the settings' backend, match its outputs, build decoder ``cls``
    (``None``: auto, :func:`_auto_decoder`)."""
    from objecttracker.network.layouts import resolve_layout

    dataset = settings.dataset.strip().upper()
    match: LayoutMatch | None = None
    if cls is None:
        cls, engine, match = _auto_decoder(path, settings, len(labels), dataset)
    else:
        engine = open_backend(path, settings.backend, input_size=settings.input_size,
                              fallback_size=getattr(cls, "default_input_size",
                                                    DEFAULT_INPUT_SIZE))
    try:
        if match is None:
            match = resolve_layout(getattr(cls, "layout"), engine.output_shapes, len(labels),
                                   engine.input_hw, model=path, dataset=dataset)
        factory: Callable[..., Detector] = cls
        return factory(engine, match, labels=labels, class_filter=class_filter,
                       confidence=settings.confidence, nms=settings.nms)
    except BaseException:
        engine.close()
        raise


def _auto_decoder(path: Path, settings: DetectorSettings, num_classes: int,
                  dataset: str) -> tuple[type[Detector], InferenceBackend, LayoutMatch]:
    """``Network.Architecture: auto``: the decoder whose layout the model's outputs match,
    with the backend opened for it and the match.

    A model with a dynamic input runs at the side its architecture names
    (``default_input_size``), as when that architecture is named: its outputs are
    tried at :data:`DEFAULT_INPUT_SIZE` first, then at each other decoder's side, and a
    match counts at the side of the decoder it picks (a YOLOX export whose H and W are
    symbolic and whose output still says ``[1, 3549, 85]`` matches at 416, not 640).
    A static input, or ``Network.InputSize``, fixes the side: one try.  When no side
    matches, the error is the first try's."""
    from objecttracker.network.common import NetworkDetector
    from objecttracker.network.layouts import LAYOUTS, resolve_layout

    decoders: dict[str, type[NetworkDetector]] = {}
    for c in _REGISTRY.values():
        if issubclass(c, NetworkDetector) and c.layout in LAYOUTS:
            decoders.setdefault(c.layout, c)
    sides = dict.fromkeys([DEFAULT_INPUT_SIZE] + [decoders[name].default_input_size
                                                  for name in LAYOUTS if name in decoders])
    first_error: UserError | None = None
    spare: tuple[type[Detector], InferenceBackend, LayoutMatch] | None = None
    try:
        for attempt, side in enumerate(sides):
            try:
                engine = open_backend(path, settings.backend, input_size=settings.input_size,
                                      fallback_size=side)
            except UserError:
                if attempt == 0:  # the model does not load (or run) as it is: that is the error
                    raise
                continue  # a dynamic model that does not run at this side: try the next one
            fixed = bool(settings.input_size) or engine.input_hw != (side, side)
            try:
                match = resolve_layout(None, engine.output_shapes, num_classes, engine.input_hw,
                                       model=path, dataset=dataset)
            except UserError as exc:
                engine.close()
                first_error = first_error or exc
                if fixed:
                    break
                continue
            cls = decoders[match.layout]
            if fixed or cls.default_input_size == side:
                if spare is not None:
                    spare[1].close()
                return cls, engine, match
            if spare is None:  # a match at a side not its decoder's: kept in case no other is
                spare = (cls, engine, match)
            else:
                engine.close()
    except BaseException:  # a stop signal, a runtime's own error: no session left open
        if spare is not None:
            spare[1].close()
        raise
    if spare is not None:
        return spare
    assert first_error is not None
    raise first_error


def architecture_name(detector: Detector) -> str | None:
    """The name ``detector``'s class is registered under (what ``auto`` picked)."""
    _load_builtins()
    return next((name for name, cls in _REGISTRY.items() if type(detector) is cls), None)
