"""The GUI screenshots of docs/usage.md, taken on a real X server (run it under
``xvfb-run -a -s "-screen 0 1400x1000x24"``):

    python scripts/gui_screenshots.py OUT_DIR [--source VIDEO] [--model MODEL]

Writes ``OUT_DIR/gui.png`` (the window at 1280x900, the demo video run to its end, the
track list and trails on, the first track on screen selected and highlighted) and
``OUT_DIR/gui_min.png`` (the same run at the window's minimum size).  Prints the sizes
and whether the status line fits (its wrapped height against the label's height).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from objecttracker.core.assets import MODEL_NAME, VIDEO_NAME, asset_dir


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--source", default=str(asset_dir() / VIDEO_NAME))
    parser.add_argument("--model", default=str(asset_dir() / MODEL_NAME))
    parser.add_argument("--frames", type=int, default=120)
    args = parser.parse_args()
    from PyQt5.QtWidgets import QApplication

    from objecttracker.gui.app import MainWindow
    from objecttracker.pipeline.config import load_config

    app = QApplication([sys.argv[0]])
    config = load_config(None).with_overrides({
        "Source.Path": args.source, "Network.Model": args.model, "Logger.Status": False,
        "Source.MaxFrames": args.frames}, origin="screenshots")
    args.out.mkdir(parents=True, exist_ok=True)
    settings = Path(tempfile.mkdtemp()) / "gui-settings.ini"  # not the user's recent list
    for name, minimum in (("gui.png", False), ("gui_min.png", True)):
        window = MainWindow(config, settings_file=settings)
        window.show()
        if minimum:
            window.resize(window.minimumSizeHint())
        while window.worker.alive or window.worker.mailbox.snapshot().status.state == "running":
            app.processEvents()
            time.sleep(0.01)
        settle(app)  # the last snapshot drawn, the layout settled
        rows = [row for row in window.controller.tracks.rows() if row.on_screen]
        if rows and not minimum:
            window.track_list.selected_id = rows[0].id  # drawn highlighted
            settle(app)
        label = window.status_label
        fits = label.heightForWidth(label.width()) <= label.height() + 1
        window.grab().save(str(args.out / name), "PNG")
        print(f"{name}: {window.width()}x{window.height()}, status line fits: {fits}: "
              f"{label.text()}")
        window.close()
    return 0


def settle(app) -> None:
    for _ in range(50):
        app.processEvents()
        time.sleep(0.02)


if __name__ == "__main__":
    sys.exit(main())
