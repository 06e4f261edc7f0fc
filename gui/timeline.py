"""The timeline under the views: what happened to every frame, and the FPS over time.

Three pieces, each usable on its own:

* :class:`FrameLog`, a pipeline sink (any thread, no Qt): it notes each result's frame
  index and source (``network`` | ``tracker`` | ``dropped``), which the GUI thread takes
  with :meth:`FrameLog.drain` on its timer.  The worker's :class:`Mailbox` keeps only
  the *latest* results, so the timeline needs this to see every frame; pass it as one
  of :class:`~objecttracker.gui.worker.PipelineWorker`'s ``extra_sinks``.
* :class:`Timeline`, the data (numpy only: no Qt object, no QApplication, no display;
  only the module imports PyQt5 and pyqtgraph): one entry per frame, its
  kind and the network, tracker and pipeline FPS figures at the time it was added.
  Appending is O(1) amortised (the buffers double when full); :meth:`Timeline.strip`
  bins the kinds for drawing, O(frames) in numpy.
* :class:`TimelineWidget`, the drawing (GUI thread only): the kinds as a coloured strip
  (a lane each for detected, tracked, dropped), the three FPS figures as lines, both
  over the frame index, a marker on the current frame, and the legend in a row of its
  own above them (:class:`RowLegend`: it never covers a curve).
  :meth:`~TimelineWidget.add` only stores; the caller calls
  :meth:`~TimelineWidget.refresh` from its display timer, which redraws only when
  something changed, and at most ``max_rate`` times a second.

Typical use on the GUI thread, per display tick::

    status = snapshot.status
    timeline.add(TimelineRecord(index, kind, status.fps_network, status.fps_tracker,
                                status.fps_pipeline) for index, kind in frame_log.drain())
    if snapshot.latest is not None:
        timeline.set_current(snapshot.latest.index)  # the frame the Output view shows
    timeline.refresh()

Why pyqtgraph and not matplotlib's Qt canvas: the timeline is redrawn many times a
second while the pipeline runs, on the same GUI thread that shows the four views.
pyqtgraph draws its items with Qt's ``QPainter`` (C++) in the normal Qt paint,
``setData`` on a curve just takes the arrays (here views of the buffers, no copy), and
long curves are clipped to the visible range and peak-downsampled to about two points
per pixel, so a redraw costs about the same for a thousand frames as for ten thousand.
matplotlib's ``FigureCanvasQTAgg`` re-renders the whole figure with Agg on every
``draw()`` (axes, text, every point of every line) and then copies the bitmap into Qt;
blitting would save part of that, but not with axes that rescale as the run grows.
Measured with ``python -m bench.timeline`` (offscreen, an 800x200 widget; a tick adds
one frame, refreshes and paints the widget; the range of the medians of 60-120 ticks
over five runs on a busy 2-core Xeon VM):

======================================  ==========  ==========  ===========
frames in the timeline                  1,000       10,000      100,000
======================================  ==========  ==========  ===========
pyqtgraph: add + refresh                0.3-0.5 ms  0.7-1.4 ms  2.5-3.4 ms
pyqtgraph: add + refresh + paint        3.5-4.6 ms  2.6-4.3 ms  4.3-5.2 ms
matplotlib Agg: the same figure, draw   16-21 ms    19-25 ms    43-70 ms
======================================  ==========  ==========  ===========

:meth:`Timeline.add` costs about 1 µs per frame whatever the length (0.8-1.2 µs).
Most of a pyqtgraph tick is its Python work for axes whose range moved, hence the
default ``max_rate`` of 20 redraws a second.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence

import numpy as np
from PyQt5.QtCore import QRectF, Qt  # PyQt5 first: pyqtgraph then uses this binding
from PyQt5.QtGui import QFont, QResizeEvent
from PyQt5.QtWidgets import QSizePolicy, QVBoxLayout, QWidget

import pyqtgraph as pg  # isort: skip (after PyQt5 on purpose)

__all__ = ["KINDS", "KIND_COLORS", "FPS_NAMES", "TimelineRecord", "FrameLog", "Timeline",
           "TimelineWidget", "strip_image"]

#: The kinds of frame, as :attr:`FrameResult.source <objecttracker.core.types.FrameResult>`
#: names them; their position is the kind's code in :class:`Timeline`'s buffers.
KINDS: tuple[str, ...] = ("network", "tracker", "dropped")
_CODE = {kind: code for code, kind in enumerate(KINDS)}
#: RGB per kind in the strip: detected (network) blue, tracked green, dropped red.
KIND_COLORS: dict[str, tuple[int, int, int]] = {
    "network": (66, 135, 245), "tracker": (60, 190, 90), "dropped": (230, 50, 50)}
#: How the legend and the strip's lanes name the kinds.
KIND_NAMES = {"network": "detected", "tracker": "tracked", "dropped": "dropped"}
LANE_NAMES = {"network": "det", "tracker": "trk", "dropped": "drop"}
#: The three FPS figures, in the order of :meth:`Timeline.fps`'s columns.
FPS_NAMES: tuple[str, ...] = ("network", "tracker", "pipeline")
FPS_COLORS: tuple[tuple[int, int, int], ...] = ((66, 135, 245), (60, 190, 90),
                                                 (240, 240, 240))

INITIAL_CAPACITY = 1024
#: Redraws per second at most, by default: the timeline need not move at screen rate.
MAX_RATE = 20.0
#: The strip is drawn with at most this many columns; longer runs are binned.
STRIP_COLUMNS = 2048
AXIS_WIDTH = 40
#: The opacity of a strip cell holding a few frames of its kind among many others.
MIN_ALPHA = 110
#: Curve points drawn per pixel of width, about (peak downsampling keeps two per bin).
DOWNSAMPLE_FACTOR = 1.0
#: Frames a :class:`FrameLog` holds for the GUI before it forgets the oldest.
LOG_LIMIT = 100_000
#: Legend columns tried, most first, until its row fits the widget's width.
LEGEND_COLUMNS = (6, 3, 2)


@dataclass(frozen=True)
class TimelineRecord:
    """One frame: its index, its kind and the FPS figures when it was added.

    ``kind`` is ``"network"`` (detected), ``"tracker"`` (carried by the trackers) or
    ``"dropped"``; an FPS figure not known is ``nan`` (drawn as a gap).
    """

    index: int
    kind: str
    fps_network: float = math.nan
    fps_tracker: float = math.nan
    fps_pipeline: float = math.nan

    @classmethod
    def of(cls, result: Any, fps: Sequence[float] = (math.nan,) * 3) -> TimelineRecord:
        """The record of a :class:`~objecttracker.core.types.FrameResult` (its ``index``
        and ``source``), with ``fps`` = (network, tracker, pipeline)."""
        net, trk, pipe = fps
        return cls(int(result.index), str(result.source), float(net), float(trk),
                   float(pipe))


class FrameLog:
    """A pipeline sink that notes ``(index, source)`` of every result, for the GUI.

    Callable from any thread (the pipeline's ``gui-pipeline`` thread); :meth:`drain`
    (the GUI thread) takes what was noted since the last call.  It keeps at most
    ``limit`` frames: if the GUI stops draining, the oldest are forgotten and counted
    in :attr:`lost`, so it never grows without bound.  Costs well under a microsecond
    per frame and holds no reference to the result or its image.
    """

    def __init__(self, limit: int = LOG_LIMIT) -> None:
        self._lock = threading.Lock()
        self._items: deque[tuple[int, str]] = deque()
        self._limit = max(1, int(limit))
        self.lost = 0

    def __call__(self, result: Any) -> None:
        item = (int(result.index), str(result.source))
        with self._lock:
            if len(self._items) >= self._limit:
                self._items.popleft()
                self.lost += 1
            self._items.append(item)

    def drain(self) -> list[tuple[int, str]]:
        """The ``(index, source)`` pairs noted since the last call, oldest first."""
        with self._lock:
            items = list(self._items)
            self._items.clear()
        return items


class Timeline:
    """Per-frame kinds and FPS figures in growing numpy buffers (no Qt).

    One entry per frame index, kept sorted by index.  Frames normally come in order and
    are appended (O(1) amortised); a record for an index already held replaces that
    entry, and one that comes late is inserted in its place (O(frames), rare), so there
    is never more than one entry per frame.  :attr:`version` changes with every change,
    which is how a view knows it must redraw.
    """

    def __init__(self, capacity: int = INITIAL_CAPACITY) -> None:
        self._capacity = max(1, int(capacity))
        self._index = np.zeros(self._capacity, np.int64)
        self._kind = np.zeros(self._capacity, np.int8)
        self._fps = np.zeros((self._capacity, 3), np.float32)
        self._n = 0
        self.version = 0

    # -- writing ---------------------------------------------------------------------
    def add(self, records: Iterable[TimelineRecord] | TimelineRecord) -> int:
        """Add one record or many; returns how many were given.

        Raises :class:`ValueError` for an unknown kind (nothing of that record stored)."""
        if isinstance(records, TimelineRecord):
            records = (records,)
        count = 0
        for record in records:
            code = _CODE.get(record.kind)
            if code is None:
                raise ValueError(f"unknown frame kind {record.kind!r}: expected one of "
                                 f"{', '.join(KINDS)}")
            self._put(int(record.index), code,
                      (record.fps_network, record.fps_tracker, record.fps_pipeline))
            count += 1
        if count:
            self.version += 1
        return count

    def _put(self, index: int, code: int, fps: tuple[float, float, float]) -> None:
        n = self._n
        if n == 0 or index > self._index[n - 1]:  # the usual case: the next frame
            if n == self._capacity:
                self._grow()
            self._index[n], self._kind[n], self._fps[n] = index, code, fps
            self._n = n + 1
            return
        at = int(np.searchsorted(self._index[:n], index))
        if self._index[at] == index:  # the same frame again: the newer record wins
            self._kind[at], self._fps[at] = code, fps
            return
        if n == self._capacity:
            self._grow()
        self._index[at + 1:n + 1] = self._index[at:n].copy()
        self._kind[at + 1:n + 1] = self._kind[at:n].copy()
        self._fps[at + 1:n + 1] = self._fps[at:n].copy()
        self._index[at], self._kind[at], self._fps[at] = index, code, fps
        self._n = n + 1

    def _grow(self) -> None:
        self._capacity *= 2
        for name in ("_index", "_kind", "_fps"):
            old = getattr(self, name)
            new = np.zeros((self._capacity,) + old.shape[1:], old.dtype)
            new[:self._n] = old[:self._n]
            setattr(self, name, new)

    def clear(self) -> None:
        """Forget every entry (a new run); the buffers keep their capacity."""
        self._n = 0
        self.version += 1

    # -- reading ---------------------------------------------------------------------
    def __len__(self) -> int:
        return self._n

    @property
    def capacity(self) -> int:
        """Entries the buffers hold before they next double."""
        return self._capacity

    @property
    def indices(self) -> np.ndarray:
        """The frame indices, ascending (a read-only view, valid until the next change)."""
        return _readonly(self._index[:self._n])

    @property
    def kinds(self) -> np.ndarray:
        """Each entry's kind code (position in :data:`KINDS`; read-only view)."""
        return _readonly(self._kind[:self._n])

    @property
    def fps(self) -> np.ndarray:
        """``(n, 3)`` float32: network, tracker, pipeline FPS per entry (read-only view)."""
        return _readonly(self._fps[:self._n])

    def entries(self) -> list[TimelineRecord]:
        """Every entry as a :class:`TimelineRecord`, by frame index (for tests and dumps)."""
        return [TimelineRecord(int(i), KINDS[int(k)], float(f[0]), float(f[1]), float(f[2]))
                for i, k, f in zip(self._index[:self._n], self._kind[:self._n],
                                   self._fps[:self._n])]

    def counts(self) -> dict[str, int]:
        """How many frames of each kind."""
        per_code = np.bincount(self._kind[:self._n], minlength=len(KINDS))
        return {kind: int(per_code[code]) for code, kind in enumerate(KINDS)}

    def strip(self, columns: int = STRIP_COLUMNS) -> tuple[int, int, np.ndarray]:
        """The kinds binned for drawing: ``(first, span, counts)``.

        The frames ``first .. first + span - 1`` are split into ``min(span, columns)``
        equal columns; ``counts[c, k]`` is how many frames of kind ``KINDS[k]`` column
        ``c`` holds (all zero where frames are missing).  ``(0, 0, empty)`` when empty.
        """
        n = self._n
        if n == 0:
            return 0, 0, np.zeros((0, len(KINDS)), np.int64)
        first = int(self._index[0])
        span = int(self._index[n - 1]) - first + 1
        width = max(1, min(span, int(columns)))
        offsets = self._index[:n] - first
        column = offsets if width == span else offsets * width // span
        flat = np.bincount(column * len(KINDS) + self._kind[:n],
                           minlength=width * len(KINDS))
        return first, span, flat.reshape(width, len(KINDS))


def _readonly(view: np.ndarray) -> np.ndarray:
    view = view.view()
    view.flags.writeable = False
    return view


def strip_image(counts: np.ndarray) -> np.ndarray:
    """The strip as an RGBA ``uint8`` image, ``(columns, lanes, 4)`` (x first, as
    pyqtgraph's ``ImageItem`` takes it), from :meth:`Timeline.strip`'s counts.

    One lane per kind, ``KINDS[0]`` at the top: a column lights the lane of each kind it
    holds, in that kind's colour, more opaque the larger the kind's share of the column
    (a column of one frame lights one lane fully), so even a single dropped frame stays
    visible when a long run is binned.  A column without frames is transparent.
    """
    lanes = len(KINDS)
    image = np.zeros((len(counts), lanes, 4), np.uint8)
    total = np.maximum(counts.sum(axis=1, keepdims=True), 1)
    share = counts / total
    alpha = np.where(counts > 0, MIN_ALPHA + (255 - MIN_ALPHA) * share, 0)
    for code, kind in enumerate(KINDS):
        lane = lanes - 1 - code  # image row 0 is the bottom of the plot
        image[:, lane, :3] = KIND_COLORS[kind]
        image[:, lane, 3] = np.rint(alpha[:, code]).astype(np.uint8)
    return image


class RowLegend(pg.LegendItem):
    """The timeline's legend, in a row of its own above the FPS plot.

    Drawn inside the plot (pyqtgraph's ``addLegend``) it covered the curves: in the
    GUI's 130-pixel timeline its 40 pixels were most of the FPS plot's height.  Here
    the :class:`TimelineWidget`'s layout sizes and places it like a plot, so it never
    overlaps a plot's data area; it cannot be dragged out of its row.  Clicking an
    entry still hides or shows its curve."""

    def __init__(self, columns: int = LEGEND_COLUMNS[0]) -> None:
        super().__init__(colCount=columns, labelTextSize="8pt", frame=False)
        self.layout.setContentsMargins(AXIS_WIDTH, 0, 0, 0)  # entries start over the data
        self.layout.setHorizontalSpacing(4)
        # As wide as its entries, never wider than the widget (fit_columns chooses the
        # columns for its width); as tall as its rows.
        self.setSizePolicy(QSizePolicy.Maximum, QSizePolicy.Fixed)
        self.setMinimumWidth(0)

    def updateSize(self) -> None:
        """Its layout cell gives its size and place (pyqtgraph's moves it to 0, 0)."""
        self.updateGeometry()

    def fit_columns(self, width: float) -> None:
        """As many columns (of :data:`LEGEND_COLUMNS`) as fit in ``width`` pixels."""
        for columns in LEGEND_COLUMNS:
            self.setColumnCount(columns)
            if self.layout.effectiveSizeHint(Qt.PreferredSize).width() <= width:
                return

    def hoverEvent(self, ev: Any) -> None:
        pass  # no drag offered

    def mouseDragEvent(self, ev: Any) -> None:
        ev.ignore()  # stays in its row


class TimelineWidget(QWidget):
    """The timeline drawn with pyqtgraph: FPS lines above, the kind strip below.

    GUI thread only.  :meth:`add` and :meth:`clear` change the data and mark the widget
    out of date; :meth:`refresh` (call it from the display timer) redraws when it is.
    ``max_rate``: redraws per second at most (``None``: every :meth:`refresh` that has
    something new; ``clock`` is what it times them by).  ``window``: show only the
    latest ``window`` frames (follow the run) instead of the whole run.  Either way the
    user can zoom and pan along the frames with the mouse, which stops the following;
    the "A" button in a plot's corner resumes it.
    """

    def __init__(self, parent: QWidget | None = None, *, window: int | None = None,
                 max_rate: float | None = MAX_RATE, strip_columns: int = STRIP_COLUMNS,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(parent)
        self.setObjectName("timeline")
        self.timeline = Timeline()
        self.window = window
        self.max_rate = max_rate
        self.strip_columns = strip_columns
        self.clock = clock
        self._drawn_at = -math.inf
        self.current: int | None = None
        self.following = True  # window mode: keep the latest frames in view
        self.refreshes = 0  # redraws done (for tests and benchmarks)
        self._drawn: tuple[int, int | None] | None = None  # (version, current) drawn

        self.graphics = pg.GraphicsLayoutWidget()
        self.graphics.setObjectName("timeline-graphics")
        self.graphics.ci.layout.setContentsMargins(2, 2, 2, 2)
        self.graphics.ci.layout.setSpacing(0)
        self.legend = RowLegend()  # a row above the plots: it never covers a curve
        self.graphics.ci.addItem(self.legend, row=0, col=0)
        self.graphics.ci.layout.setAlignment(self.legend, Qt.AlignLeft | Qt.AlignVCenter)
        self.fps_plot: pg.PlotItem = self.graphics.addPlot(row=1, col=0)
        self.strip_plot: pg.PlotItem = self.graphics.addPlot(row=2, col=0)
        self.graphics.ci.layout.setRowStretchFactor(1, 2)
        self.graphics.ci.layout.setRowStretchFactor(2, 1)

        fps = self.fps_plot
        fps.setLabel("left", "FPS")
        fps.showGrid(x=True, y=True, alpha=0.2)
        fps.hideAxis("bottom")
        fps.setMouseEnabled(x=True, y=False)
        fps.getViewBox().setAutoVisible(y=True)  # the FPS axis fits the frames in view
        fps.setClipToView(True)
        fps.setDownsampling(auto=True, mode="peak")
        self.curves: dict[str, pg.PlotDataItem] = {}
        for name, color in zip(FPS_NAMES, FPS_COLORS):
            self.curves[name] = fps.plot([], [], pen=pg.mkPen(color, width=1),
                                         name=f"{name} FPS", connect="finite",
                                         autoDownsampleFactor=DOWNSAMPLE_FACTOR)
            self.legend.addItem(self.curves[name], f"{name} FPS")
        for kind in KINDS:  # legend entries for the strip's colours (no data)
            self.legend.addItem(pg.ScatterPlotItem(symbol="s", size=8, pen=None,
                                                   brush=KIND_COLORS[kind]),
                                KIND_NAMES[kind])

        strip = self.strip_plot
        strip.setXLink(fps)
        small = QFont()
        small.setPointSize(7)
        strip.getAxis("left").setStyle(tickFont=small)
        for plot in (fps, strip):  # the same width, so the two plots line up
            plot.getAxis("left").setWidth(AXIS_WIDTH)
        lanes = len(KINDS)
        strip.getAxis("left").setTicks([[((lanes - 1 - code + 0.5) / lanes, LANE_NAMES[kind])
                                          for code, kind in enumerate(KINDS)], []])
        strip.setMouseEnabled(x=True, y=False)
        strip.setYRange(0, 1, padding=0)
        strip.enableAutoRange(axis="y", enable=False)
        self.strip_image = pg.ImageItem()
        strip.addItem(self.strip_image)
        for plot in (fps, strip):
            plot.getViewBox().sigRangeChangedManually.connect(self._panned)

        self.markers = [pg.InfiniteLine(angle=90, movable=False,
                                        pen=pg.mkPen((255, 210, 0), width=1))
                        for _ in (fps, strip)]
        for plot, marker in zip((fps, strip), self.markers):
            marker.setVisible(False)
            marker.setZValue(10)
            plot.addItem(marker, ignoreBounds=True)

        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.graphics)
        self.setMinimumHeight(120)

    def resizeEvent(self, event: QResizeEvent) -> None:
        """Lay the legend out in as many columns as the new width takes."""
        super().resizeEvent(event)
        self.legend.fit_columns(event.size().width() - 4)  # less the layout's margins

    # -- data ------------------------------------------------------------------------
    def add(self, records: Iterable[TimelineRecord] | TimelineRecord) -> int:
        """Store records (see :meth:`Timeline.add`); drawn at the next :meth:`refresh`."""
        return self.timeline.add(records)

    def clear(self) -> None:
        """Forget every frame and hide the marker (a new run); redrawn at :meth:`refresh`."""
        self.timeline.clear()
        self.current = None

    def entries(self) -> list[TimelineRecord]:
        """One record per frame held, by frame index."""
        return self.timeline.entries()

    def set_current(self, index: int | None) -> None:
        """Put the marker on frame ``index`` (``None``: no marker); drawn at :meth:`refresh`."""
        self.current = None if index is None else int(index)

    def _panned(self, *_: Any) -> None:
        self.following = False  # the user zoomed or panned: stop following the run

    # -- drawing ---------------------------------------------------------------------
    @property
    def stale(self) -> bool:
        """Whether the data or the marker changed since the last redraw."""
        return self._drawn != (self.timeline.version, self.current)

    def refresh(self, force: bool = False) -> bool:
        """Redraw if anything changed since the last redraw and (unless ``force``) the
        last redraw is at least ``1 / max_rate`` seconds old; returns whether it redrew.

        Call it on every display tick: a change it skips is drawn by a later call (at
        the end of a run, call it with ``force=True`` once).  A redraw hands the curves
        views of the buffers (no copy) and recolours the strip from
        :meth:`Timeline.strip`; the painting itself is Qt's, later in the event loop."""
        if not self.stale:
            return False
        now = self.clock()
        if not force and self.max_rate and now - self._drawn_at < 1.0 / self.max_rate:
            return False  # drawn very recently: a later call draws this change
        self._drawn_at = now
        data = self.timeline
        x = data.indices
        fps = data.fps
        for column, name in enumerate(FPS_NAMES):
            self.curves[name].setData(x, fps[:, column], connect="finite")
        first, span, counts = data.strip(self.strip_columns)
        if span:
            self.strip_image.setImage(strip_image(counts), autoLevels=False,
                                      levels=(0, 255))
            self.strip_image.setRect(QRectF(first - 0.5, 0.0, float(span), 1.0))
            self.strip_image.setVisible(True)
        else:
            self.strip_image.clear()
            self.strip_image.setVisible(False)
        for marker in self.markers:
            marker.setVisible(self.current is not None)
            if self.current is not None:
                marker.setValue(self.current)
        if self.window and span:
            if self.fps_plot.getViewBox().autoRangeEnabled()[0]:
                self.following = True  # the user asked for the automatic range again
            if self.following:
                last = first + span - 1
                self.fps_plot.setXRange(max(first, last - self.window + 1) - 0.5,
                                        last + 0.5, padding=0)
        self._drawn = (data.version, self.current)
        self.refreshes += 1
        return True
