"""The PyQt5 desktop GUI (thesis section 4.3, Figure 4.4), see docs/usage.md "GUI".

Four views (Input, Output, Network, Tracker), a timeline, transport controls (play,
pause, step and step back, stop, go to frame, speed, loop), *Run continuous* and *Run
now*, a settings panel whose changes continue the run, a track list with trails,
recording, snapshots and export, a status line.  The pipeline runs on a worker thread
(:mod:`objecttracker.gui.worker`, no Qt in it); what a command means is the
:class:`~objecttracker.gui.controller.RunController`'s; the GUI thread only displays and
commands (:mod:`objecttracker.gui.app`).  Importing this package imports nothing from
Qt: headless runs never load it; :mod:`~objecttracker.gui.app`,
:mod:`~objecttracker.gui.settings_panel`, :mod:`~objecttracker.gui.views`,
:mod:`~objecttracker.gui.track_list` and :mod:`~objecttracker.gui.timeline` import PyQt5 (the timeline pyqtgraph), while
:mod:`~objecttracker.gui.render`, :mod:`~objecttracker.gui.recorder`,
:mod:`~objecttracker.gui.export`, :mod:`~objecttracker.gui.preview` and
:mod:`~objecttracker.gui.tracks` are not; the controller uses no widget and needs no
window (it imports the timeline's frame log).
"""
