"""Qt widgets for the pictures: numpy → QImage, a labelled view keeping aspect ratio,
and the frame-number box."""

from __future__ import annotations

import sys

import cv2
import numpy as np
from PyQt5.QtCore import QRect, QSize, Qt, pyqtSignal
from PyQt5.QtGui import QColor, QImage, QPalette, QPixmap
from PyQt5.QtWidgets import QFrame, QLabel, QSizePolicy, QSpinBox, QVBoxLayout, QWidget

from objecttracker.gui.render import fit

BACKGROUND = QColor(24, 24, 24)
#: A picture up to this fraction smaller than its canvas is shown as it is: the views
#: share one rendering size (the smallest canvas), and rescaling a frame in Qt for a
#: pixel or two of difference cost more than all the drawing.
SCALE_SLACK = 0.05


def bgr_to_qimage(image: np.ndarray) -> QImage:
    """A new QImage holding a copy of ``image`` (HxWx3 ``uint8`` BGR, any strides).

    The QImage allocates and owns its pixels (``Format_RGB32``, whose bytes are B, G,
    R, X on little-endian machines, so painting it is a plain copy); ``cv2.cvtColor``
    writes the converted frame straight into them through a numpy view laid out with
    the image's own row stride (``bytesPerLine``).  Nothing refers to ``image`` (or to
    any numpy buffer) afterwards, so it cannot skew or be used after it is freed.
    """
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an HxWx3 uint8 image, got {image.dtype} {image.shape}")
    height, width = image.shape[:2]
    source = np.ascontiguousarray(image)
    if sys.byteorder != "little":  # RGB32 is X, R, G, B in memory there
        return QImage(source.data, width, height, source.strides[0],
                      QImage.Format_BGR888).copy()
    qimage = QImage(width, height, QImage.Format_RGB32)
    stride = qimage.bytesPerLine()
    bits = qimage.bits()  # detaches: the memory is this QImage's own
    bits.setsize(stride * height)
    pixels = np.ndarray((height, width, 4), np.uint8, buffer=bits, strides=(stride, 4, 1))
    cv2.cvtColor(source, cv2.COLOR_BGR2BGRA, dst=pixels)
    return qimage


class ImageCanvas(QLabel):
    """Shows one picture centred, scaled to fit and keeping its aspect ratio.

    A ``QLabel`` showing a ``QPixmap``: its painting is Qt's own C++ code, which runs
    without Python's GIL, so redrawing never holds up the pipeline's Python threads.
    Pictures normally arrive already rendered at the fitting size; when the view is
    resized the last one is stretched and :attr:`resized` tells the window to render
    it again at the new size.
    """

    resized = pyqtSignal()

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setMinimumSize(160, 120)
        # Ignored: the pixmap's size must not feed back into the layout.
        self.setSizePolicy(QSizePolicy.Ignored, QSizePolicy.Ignored)
        self.setAlignment(Qt.AlignCenter)
        self.setAutoFillBackground(True)
        palette = self.palette()
        palette.setColor(QPalette.Window, BACKGROUND)
        self.setPalette(palette)
        self._image: QImage | None = None

    @property
    def image(self) -> QImage | None:
        return self._image

    def set_image(self, image: QImage | None) -> None:
        self._image = image
        if image is None or image.isNull():
            self.clear()
            return
        size = fit((image.width(), image.height()), (self.width(), self.height()))
        if not (size[0] * (1 - SCALE_SLACK) <= image.width() <= size[0]
                and size[1] * (1 - SCALE_SLACK) <= image.height() <= size[1]):
            image = image.scaled(size[0], size[1], Qt.IgnoreAspectRatio,
                                 Qt.SmoothTransformation)
        self.setPixmap(QPixmap.fromImage(image))

    def image_rect(self) -> QRect:
        """Where the picture is drawn, in this widget's coordinates."""
        pixmap = self.pixmap()
        if pixmap is None or pixmap.isNull():
            return QRect()
        w, h = pixmap.width(), pixmap.height()
        return QRect((self.width() - w) // 2, (self.height() - h) // 2, w, h)

    def sizeHint(self) -> QSize:  # noqa: N802 - Qt's name
        return QSize(480, 360)

    def resizeEvent(self, event) -> None:  # noqa: N802 - Qt's name
        super().resizeEvent(event)
        if self._image is not None:
            self.set_image(self._image)  # stretched until the window draws it anew
        self.resized.emit()


class FrameView(QFrame):
    """A titled view: the title above, the picture below (aspect ratio kept).
    A double click emits :attr:`double_clicked` (the window shows this view alone)."""

    double_clicked = pyqtSignal()

    def __init__(self, title: str, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName(title.lower())
        self.setFrameShape(QFrame.StyledPanel)
        # A click on the picture takes the focus from a field: keys are the window's.
        self.setFocusPolicy(Qt.ClickFocus)
        self.title = QLabel(f"<b>{title}</b>")
        self.title.setObjectName(f"{title.lower()}-title")
        self.canvas = ImageCanvas()
        layout = QVBoxLayout(self)
        layout.setContentsMargins(4, 2, 4, 4)
        layout.setSpacing(2)
        layout.addWidget(self.title)
        layout.addWidget(self.canvas, 1)
        self.frames_shown = 0
        self.last_index: int | None = None
        self.source: object = None  # what was last rendered (to skip re-rendering it)
        self.shown_at = float("-inf")  # time.monotonic() of the last redraw

    def show_image(self, image: QImage, index: int | None) -> None:
        self.canvas.set_image(image)
        self.frames_shown += 1
        self.last_index = index

    def clear(self) -> None:
        self.canvas.set_image(None)
        self.source = None
        self.last_index = None

    def mouseDoubleClickEvent(self, event) -> None:  # noqa: N802 - Qt's name
        self.double_clicked.emit()
        event.accept()


class FrameNumberBox(QSpinBox):
    """A frame number that acts on Enter only (:attr:`submitted`): leaving the box
    (Tab, a click elsewhere) does not go to the frame typed in it again."""

    submitted = pyqtSignal(int)

    def keyPressEvent(self, event) -> None:  # noqa: N802 - Qt's name
        super().keyPressEvent(event)  # (Enter makes the text the value first)
        if event.key() in (Qt.Key_Return, Qt.Key_Enter):
            self.submitted.emit(self.value())
