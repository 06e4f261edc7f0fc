"""Output layouts of the supported detector families, recognised from output shapes.

A layout says which output tensors a decoder needs, by shape only (never by name:
exporters scramble names, e.g. the NanoDet file's ``cls_score1`` holds box logits). A
matcher gets the model's concrete output shapes (graph order), the class count ``C``
of the configured label set and the input ``(H, W)`` and returns a
:class:`LayoutMatch` (which outputs, in the decoder's role order) or ``None``:

========== ======================================================= ===================
layout     outputs                                                 rows ``N``
========== ======================================================= ===================
yolox      ``[1, N, 5+C]``                                         cells at 8/16/32
yolov5     ``[1, N, 5+C]``                                         3 x cells at 8/16/32
                                                                   (or 8..64, P6)
yolov8     ``[1, 4+C, N]``                                         cells at 8/16/32
                                                                   (or 8..64, P6)
fastestdet ``[1, 5+C, H/16, W/16]``
nanodet    ``[N_s, C]`` and ``[N_s, 4*bins]`` per stride 8/16/32   ``N_s`` cells
========== ======================================================= ===================

with "cells at s" meaning ``(H//s) * (W//s)``. The row counts make the layouts
mutually exclusive (YOLOX has one row per cell, YOLOv5 three anchors per cell), so
``Network.Architecture: auto`` can pick the one that matches, and a named
architecture can be checked against the model before the first frame.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from objecttracker.core.errors import UserError

Shape = tuple[int, ...]
HW = tuple[int, int]

STRIDES = (8, 16, 32)
STRIDES_P6 = (8, 16, 32, 64)
YOLOV5_ANCHORS = 3
FASTESTDET_STRIDE = 16


@dataclass(frozen=True)
class LayoutMatch:
    """Where a decoder finds its tensors: ``outputs`` are indices into the outputs list.

    ``strides`` are the head's strides (grid layouts); ``bins`` is NanoDet's
    distribution bins per box side (``reg_max + 1``), 0 elsewhere.
    """

    layout: str
    outputs: tuple[int, ...]
    strides: tuple[int, ...] = ()
    bins: int = 0


def cells(hw: HW, strides: Sequence[int]) -> list[int]:
    """Grid cells per stride for an ``(H, W)`` input."""
    return [(hw[0] // s) * (hw[1] // s) for s in strides]


def _the_one(shapes: Sequence[Shape], wanted: set[Shape]) -> int | None:
    """The index of the single output whose shape is in ``wanted`` (None: zero or several)."""
    hits = [i for i, shape in enumerate(shapes) if tuple(shape) in wanted]
    return hits[0] if len(hits) == 1 else None


def _yolox(shapes: Sequence[Shape], c: int, hw: HW) -> LayoutMatch | None:
    i = _the_one(shapes, {(1, sum(cells(hw, STRIDES)), 5 + c)})
    return None if i is None else LayoutMatch("yolox", (i,), STRIDES)


def _yolov5_rows(hw: HW) -> list[int]:
    return [YOLOV5_ANCHORS * sum(cells(hw, s)) for s in (STRIDES, STRIDES_P6)]


def _yolov5(shapes: Sequence[Shape], c: int, hw: HW) -> LayoutMatch | None:
    i = _the_one(shapes, {(1, n, 5 + c) for n in _yolov5_rows(hw)})
    return None if i is None else LayoutMatch("yolov5", (i,))


def _yolov8_rows(hw: HW) -> list[int]:
    return [sum(cells(hw, s)) for s in (STRIDES, STRIDES_P6)]


def _yolov8(shapes: Sequence[Shape], c: int, hw: HW) -> LayoutMatch | None:
    i = _the_one(shapes, {(1, 4 + c, n) for n in _yolov8_rows(hw)})
    return None if i is None else LayoutMatch("yolov8", (i,))


def _fastestdet(shapes: Sequence[Shape], c: int, hw: HW) -> LayoutMatch | None:
    grid = (hw[0] // FASTESTDET_STRIDE, hw[1] // FASTESTDET_STRIDE)
    i = _the_one(shapes, {(1, 5 + c) + grid})
    return None if i is None else LayoutMatch("fastestdet", (i,), (FASTESTDET_STRIDE,))


def _nanodet(shapes: Sequence[Shape], c: int, hw: HW) -> LayoutMatch | None:
    """Three class and three box tensors, told apart by width and paired by row count."""
    flat = [tuple(s[1:]) if len(s) == 3 and s[0] == 1 else tuple(s) for s in shapes]
    order: list[int] = []
    bins = 0
    for n in cells(hw, STRIDES):
        same_rows = [i for i, s in enumerate(flat) if len(s) == 2 and s[0] == n]
        cls = [i for i in same_rows if flat[i][1] == c]
        box = [i for i in same_rows if flat[i][1] != c and flat[i][1] % 4 == 0
               and flat[i][1] >= 8]
        if len(cls) != 1 or len(box) != 1:
            return None
        level_bins = flat[box[0]][1] // 4
        if bins and level_bins != bins:
            return None
        bins = level_bins
        order += [cls[0], box[0]]
    return LayoutMatch("nanodet", tuple(order), STRIDES, bins)


def _expected_yolox(c: int, hw: HW) -> str:
    return f"[1, {sum(cells(hw, STRIDES))}, {5 + c}]"


def _expected_yolov5(c: int, hw: HW) -> str:
    n3, n4 = _yolov5_rows(hw)
    return f"[1, {n3}, {5 + c}] (P6 head: [1, {n4}, {5 + c}])"


def _expected_yolov8(c: int, hw: HW) -> str:
    n3, n4 = _yolov8_rows(hw)
    return f"[1, {4 + c}, {n3}] (P6 head: [1, {4 + c}, {n4}])"


def _expected_fastestdet(c: int, hw: HW) -> str:
    return f"[1, {5 + c}, {hw[0] // FASTESTDET_STRIDE}, {hw[1] // FASTESTDET_STRIDE}]"


def _expected_nanodet(c: int, hw: HW) -> str:
    rows = cells(hw, STRIDES)
    return (" ".join(f"[{n}, {c}]" for n in rows) + " and "
            + " ".join(f"[{n}, 4*bins]" for n in rows) + " in any order")


#: What :func:`resolve_layout`'s list of every layout leaves out: P6 heads, NanoDet's box rows.
_BRIEF = re.compile(r"( and .* in any order)| \(P6 head: [^)]*\)")


def _brief(expected: str) -> str:
    return _BRIEF.sub(lambda m: " +boxes" if m.group(1) else "", expected)


@dataclass(frozen=True)
class Layout:
    """A named layout: its matcher and a description of the shapes it expects."""

    name: str
    match: Callable[[Sequence[Shape], int, HW], LayoutMatch | None]
    expected: Callable[[int, HW], str]


#: Every known layout by architecture name, in the order ``auto`` reports them.
LAYOUTS: dict[str, Layout] = {
    layout.name: layout for layout in (
        Layout("yolox", _yolox, _expected_yolox),
        Layout("nanodet", _nanodet, _expected_nanodet),
        Layout("fastestdet", _fastestdet, _expected_fastestdet),
        Layout("yolov5", _yolov5, _expected_yolov5),
        Layout("yolov8", _yolov8, _expected_yolov8),
    )
}


def format_shapes(shapes: Sequence[Shape]) -> str:
    """``[1, 3549, 85] [1600, 80]`` - the found shapes for error messages."""
    return " ".join("[" + ", ".join(str(d) for d in s) + "]" for s in shapes) or "none"


def match_layout(name: str, shapes: Sequence[Shape], num_classes: int,
                 hw: HW) -> LayoutMatch | None:
    """The match of layout ``name`` on these output shapes, or ``None``."""
    return LAYOUTS[name].match([tuple(s) for s in shapes], num_classes, hw)


def detect_layouts(shapes: Sequence[Shape], num_classes: int, hw: HW) -> list[LayoutMatch]:
    """Every layout these output shapes match (at most one for real models)."""
    found = (layout.match([tuple(s) for s in shapes], num_classes, hw)
             for layout in LAYOUTS.values())
    return [m for m in found if m is not None]


def resolve_layout(
    architecture: str | None,
    shapes: Sequence[Shape],
    num_classes: int,
    hw: HW,
    *,
    model: str | Path,
    dataset: str,
) -> LayoutMatch:
    """Match the named layout (``None``: detect it); a mismatch is one :class:`UserError` line.

    The message lists the shapes found and the shapes expected at this input size
    and class count, since both a wrong architecture and a wrong ``Network.Dataset``
    show up as a shape mismatch.
    """
    context = (f"with {num_classes} classes ({dataset}) at input {hw[0]}x{hw[1]}: "
               f"outputs {format_shapes(shapes)}")
    if architecture is not None:
        found = match_layout(architecture, shapes, num_classes, hw)
        if found is None:
            raise UserError(
                f"model {model} does not match architecture '{architecture}' {context}; "
                f"expected {LAYOUTS[architecture].expected(num_classes, hw)}")
        return found
    matches = detect_layouts(shapes, num_classes, hw)
    if len(matches) == 1:
        return matches[0]
    if not matches:
        # Each layout's main shapes only, and the model's file name: one short line.
        expected = "; ".join(f"{name} {_brief(layout.expected(num_classes, hw))}"
                             for name, layout in LAYOUTS.items())
        raise UserError(f"model {Path(model).name} matches no known layout {context}; "
                        f"expected one of: {expected}")
    names = ", ".join(m.layout for m in matches)
    raise UserError(f"model {model} matches several layouts ({names}) {context}; "
                    "set Network.Architecture to one of them")
