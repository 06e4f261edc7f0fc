"""The PyQt5 desktop GUI (thesis section 4.3, Figure 4.4), see docs/usage.md "GUI".

Four views (Input, Output, Network, Tracker), a timeline, transport controls (play,
pause, step, stop, seek, speed), detection on/off and *Run now*, a settings panel,
recording and snapshots, a status line.  The pipeline runs on a worker thread
(:mod:`objecttracker.gui.worker`, no Qt in it); the GUI thread only displays and commands
(:mod:`objecttracker.gui.app`).  Importing this package imports nothing from Qt: headless
runs never load it; :mod:`~objecttracker.gui.app`, :mod:`~objecttracker.gui.views` and
:mod:`~objecttracker.gui.timeline` import PyQt5 (the timeline pyqtgraph), while
:mod:`~objecttracker.gui.render` and :mod:`~objecttracker.gui.recorder` are numpy/OpenCV.
"""
