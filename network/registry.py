"""Detector architectures by name, and the one factory the pipeline uses to build them.

Architectures register themselves with :func:`register`; the configuration names one
(``architecture: yolox``) and :func:`create_detector` turns the user's settings into a
ready :class:`~network.base.Detector`, reporting every user mistake (unknown name,
missing or unreadable model, unknown class) as a one-line :class:`UserError`.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Callable, TypeVar

from network.base import Detector
from network.labels import load_labels, resolve_class_filter
from pipeline.errors import UserError

_REGISTRY: dict[str, type[Detector]] = {}

# Modules that register the built-in architectures; imported on first use so that
# `import network.registry` stays cheap and there is no import cycle.
_BUILTIN_MODULES: tuple[str, ...] = ("network.yolox",)
_builtins_loaded = False

D = TypeVar("D", bound=type[Detector])


def register(name: str) -> Callable[[D], D]:
    """Class decorator: make a :class:`Detector` subclass available under ``name``.

    The class is constructed by :func:`create_detector` as
    ``cls(model_path, *, labels, class_filter, confidence, nms, input_size, backend,
    threads)``; it may list the backends it supports in a ``backends`` attribute.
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
            importlib.import_module(module)
        _builtins_loaded = True


def available() -> list[str]:
    """Registered architecture names, sorted."""
    _load_builtins()
    return sorted(_REGISTRY)


def create_detector(
    architecture: str,
    model: str | Path,
    *,
    confidence: float,
    nms: float,
    input_size: int | None,
    classes: list[str],
    dataset: str,
    backend: str = "onnxruntime",
    threads: int = 0,
) -> Detector:
    """Build the detector for ``architecture`` from the user's settings.

    ``confidence`` is the minimum score kept, ``nms`` the IoU threshold of class-aware
    NMS, ``input_size`` the network side for models with dynamic input (ignored
    otherwise), ``classes`` the class names to keep (empty: all) from ``dataset``'s
    label list, ``threads`` the backend's intra-op thread count (0: its default).
    Raises :class:`UserError` for anything the user can fix.
    """
    names = available()
    cls = _REGISTRY.get(architecture.strip().lower())
    if cls is None:
        raise UserError(
            f"unknown detector architecture '{architecture}'; valid: {', '.join(names)}"
        )
    backends: tuple[str, ...] = tuple(getattr(cls, "backends", ("onnxruntime",)))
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
    if threads < 0:
        raise UserError(f"threads must be 0 (default) or positive, got {threads}")

    path = Path(model).expanduser()
    if not path.is_file():
        raise UserError(f"model not found: {path}")

    labels = load_labels(dataset)
    class_filter = resolve_class_filter(labels, list(classes), dataset.strip().upper())
    # Registered classes take the settings as keywords (see register()).
    factory: Callable[..., Detector] = cls
    return factory(
        path,
        labels=labels,
        class_filter=class_filter,
        confidence=confidence,
        nms=nms,
        input_size=input_size,
        backend=backend,
        threads=threads,
    )
