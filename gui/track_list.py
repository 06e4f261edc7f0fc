"""The track list (GUI thread only): ID, class, age and score per row, tracks off
screen greyed out; clicking a row follows that track
(:attr:`TrackListWidget.track_selected`), clicking it again lets it go.  Its rows are
:class:`~objecttracker.gui.tracks.TrackRow` objects of a
:class:`~objecttracker.gui.tracks.TrackHistory`.
"""

from __future__ import annotations

from typing import Sequence

from PyQt5.QtCore import Qt, pyqtSignal
from PyQt5.QtGui import QBrush, QColor, QMouseEvent, QPalette
from PyQt5.QtWidgets import (QAbstractItemView, QHeaderView, QTableWidget,
                             QTableWidgetItem, QWidget)

from objecttracker.gui.tracks import TrackRow


#: The list's columns: header, and whether the values are numbers (right-aligned).
COLUMNS: tuple[tuple[str, bool], ...] = (("ID", True), ("class", False), ("age", True),
                                          ("score", True))
OFF_SCREEN_COLOR = QColor(128, 128, 128)


class TrackListWidget(QTableWidget):
    """The tracks as a table (ID, class, age in frames, last score), GUI thread only.

    :meth:`show_rows` updates it in place, and does nothing when the rows did not
    change; tracks off screen are greyed out.  A click on a row selects its track and
    emits :attr:`track_selected` with the ID; a click on the selected row, or below the
    rows, clears the selection and emits ``None``.  The selected ID stays selected
    across updates, wherever its row moves (and while it is not listed at all).
    The rows keep the order they are given (no sorting by header).
    """

    track_selected = pyqtSignal(object)  # int | None

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(0, len(COLUMNS), parent)
        self.setHorizontalHeaderLabels([name for name, _ in COLUMNS])
        self.setSelectionBehavior(QAbstractItemView.SelectRows)
        self.setSelectionMode(QAbstractItemView.SingleSelection)
        self.setEditTriggers(QAbstractItemView.NoEditTriggers)
        self.setHorizontalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
        self.setWordWrap(False)
        self.setTextElideMode(Qt.ElideRight)
        self.verticalHeader().setVisible(False)
        self.verticalHeader().setDefaultSectionSize(self.fontMetrics().height() + 6)
        header = self.horizontalHeader()
        header.setMinimumSectionSize(24)
        widths = (self.fontMetrics().horizontalAdvance("00000") + 12,
                  0, self.fontMetrics().horizontalAdvance("00000") + 12,
                  self.fontMetrics().horizontalAdvance("0.00") + 16)
        for column, width in enumerate(widths):
            if column == 1:  # the class takes what is left, elided when short of room
                header.setSectionResizeMode(column, QHeaderView.Stretch)
            else:
                header.setSectionResizeMode(column, QHeaderView.Fixed)
                self.setColumnWidth(column, width)
        self._shown: tuple[TrackRow, ...] = ()
        self._selected: int | None = None
        self._updating = False
        self._on_screen_brush = QBrush(self.palette().color(QPalette.Text))
        self._off_screen_brush = QBrush(OFF_SCREEN_COLOR)
        self.itemSelectionChanged.connect(self._selection_changed)

    @property
    def selected_id(self) -> int | None:
        """The followed track's ID, ``None`` when no track is selected."""
        return self._selected

    @selected_id.setter
    def selected_id(self, track_id: int | None) -> None:
        """Select ``track_id`` (``None``: clear); emits :attr:`track_selected` if it
        changes."""
        changed = track_id != self._selected
        self._selected = track_id
        self._select_row_of(track_id)
        if changed:
            self.track_selected.emit(track_id)

    def show_rows(self, rows: Sequence[TrackRow]) -> bool:
        """Show ``rows`` in their order; ``False`` (and nothing done) when they are the
        ones shown already.  Cells are updated in place, only where their text or
        colour changed."""
        rows = tuple(rows)
        if rows == self._shown:
            return False
        self._updating = True
        try:
            self.setRowCount(len(rows))
            for number, row in enumerate(rows):
                self._show_row(number, row)
            self._shown = rows
            self._select_row_of(self._selected)
        finally:
            self._updating = False
        return True

    def _show_row(self, number: int, row: TrackRow) -> None:
        texts = (str(row.id), row.label, str(row.age), f"{row.last_score:.2f}")
        brush = self._on_screen_brush if row.on_screen else self._off_screen_brush
        for column, (text, (_, numeric)) in enumerate(zip(texts, COLUMNS)):
            item = self.item(number, column)
            if item is None:
                item = QTableWidgetItem(text)
                item.setTextAlignment(int((Qt.AlignRight if numeric else Qt.AlignLeft)
                                          | Qt.AlignVCenter))
                self.setItem(number, column, item)
            elif item.text() != text:
                item.setText(text)
            if item.foreground() != brush:
                item.setForeground(brush)
            if column == 0:
                item.setData(Qt.UserRole, row.id)

    def _row_id(self, number: int) -> int | None:
        item = self.item(number, 0)
        return None if item is None else item.data(Qt.UserRole)

    def _select_row_of(self, track_id: int | None) -> None:
        """Select ``track_id``'s row without emitting (none: clear the selection)."""
        number = next((n for n, row in enumerate(self._shown) if row.id == track_id), None)
        blocked = self.blockSignals(True)  # the selection follows the ID: nothing new
        try:
            if number is None:
                self.clearSelection()
            elif self.selectionModel().selectedRows() != [self.model().index(number, 0)]:
                self.selectRow(number)
        finally:
            self.blockSignals(blocked)
        self.viewport().update()

    def _selection_changed(self) -> None:
        if self._updating:
            return
        selected = self.selectionModel().selectedRows()
        track_id = self._row_id(selected[0].row()) if selected else None
        if track_id != self._selected:
            self._selected = track_id
            self.track_selected.emit(track_id)

    def mousePressEvent(self, event: QMouseEvent) -> None:  # noqa: N802 - Qt's name
        """A click on the selected row or on no row lets the track go; any other
        click is Qt's (it selects the row under it)."""
        if event.button() == Qt.LeftButton:
            index = self.indexAt(event.pos())
            if not index.isValid() or self._row_id(index.row()) == self._selected:
                self.selected_id = None
                event.accept()
                return
        super().mousePressEvent(event)
