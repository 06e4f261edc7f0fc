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
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Callable, TypeVar

from objecttracker.core.assets import missing_asset_hint
from objecttracker.core.errors import UserError
from objecttracker.network.backends import (BACKENDS, DEFAULT_INPUT_SIZE, BackendSettings,
                                            open_backend)
from objecttracker.network.base import Detector
from objecttracker.network.labels import load_labels, resolve_class_filter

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


def create_detector(settings: DetectorSettings) -> Detector:
    """Build the detector ``settings`` describe (``architecture``: a registered name or
    ``auto``).  Raises :class:`UserError` for anything the user can fix.
    """
    from objecttracker.network.common import NetworkDetector

    names = available()
    architecture, backend = settings.architecture, settings.backend.name
    confidence, nms, input_size = settings.confidence, settings.nms, settings.input_size
    key = architecture.strip().lower()
    cls = _REGISTRY.get(key)
    if cls is None and key != AUTO:
        raise UserError(
            f"unknown detector architecture '{architecture}'; valid: "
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

    path = Path(settings.model).expanduser()
    if not path.is_file():
        raise UserError(f"model not found: {path}{missing_asset_hint(path)}")

    labels = load_labels(settings.dataset)
    class_filter = resolve_class_filter(labels, list(settings.classes),
                                        settings.dataset.strip().upper())
    if not decoder:
        # Registered classes take the settings as keywords (see the module docstring).
        factory: Callable[..., Detector] = cls  # type: ignore[assignment]
        return factory(
            path,
            labels=labels,
            class_filter=class_filter,
            confidence=confidence,
            nms=nms,
        )
    return _create_decoder(cls, path, settings, labels, class_filter)


def _create_decoder(cls: type[Detector] | None, path: Path, settings: DetectorSettings,
                    labels: list[str], class_filter: set[int] | None) -> Detector:
    """Open ``path`` on the settings' backend, match its outputs, build decoder ``cls``
    (``None``: auto)."""
    from objecttracker.network.layouts import resolve_layout

    layout = None if cls is None else getattr(cls, "layout")
    fallback = getattr(cls, "default_input_size", DEFAULT_INPUT_SIZE)
    engine = open_backend(path, settings.backend, input_size=settings.input_size,
                          fallback_size=fallback)
    try:
        match = resolve_layout(layout, engine.output_shapes, len(labels),
                               engine.input_hw, model=path,
                               dataset=settings.dataset.strip().upper())
        if cls is None:  # auto: the decoder registered for the layout found
            cls = next(c for c in _REGISTRY.values() if getattr(c, "layout", None) == match.layout)
        factory: Callable[..., Detector] = cls
        return factory(engine, match, labels=labels, class_filter=class_filter,
                       confidence=settings.confidence, nms=settings.nms)
    except BaseException:
        engine.close()
        raise


def architecture_name(detector: Detector) -> str | None:
    """The name ``detector``'s class is registered under (what ``auto`` picked)."""
    _load_builtins()
    return next((name for name, cls in _REGISTRY.items() if type(detector) is cls), None)
