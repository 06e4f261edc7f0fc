"""The PyQt5 desktop GUI (thesis section 4.3, Figure 4.4).

Four views (Input, Output, Network, Tracker), *Run now* / *Run continuous*, a status
line, File → Open, a device index and a detector/tracker choice.  The pipeline runs on
a worker thread (:mod:`objecttracker.gui.worker`, no Qt in it); the GUI thread only displays and
commands (:mod:`objecttracker.gui.app`).  Importing this package imports nothing from Qt: headless
runs never load it, and only :mod:`objecttracker.gui.app` and :mod:`objecttracker.gui.views` import PyQt5.
"""
