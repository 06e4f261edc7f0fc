"""The PyQt5 GUI: views, Run now / Run continuous, status line, closing, restarting,
headless runs without Qt, and a real X window under Xvfb (screenshot not blank).

The window tests run Qt's ``offscreen`` platform (set before Qt starts) on the real
TUD-Campus sequence with the real YOLOX-nano model.  The runs that must be watched
while they go on replay the sequence at 15 FPS (``realtime``, regime controller off),
so they last a few seconds whatever the machine's speed.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import struct
import subprocess
import sys
import textwrap
import threading
import zlib
from pathlib import Path
from typing import Any

os.environ["QT_QPA_PLATFORM"] = "offscreen"  # before any QApplication exists

import numpy as np
import pytest
import yaml

from tests.conftest import REPO_ROOT, demo_video
from tests.test_bad_inputs import no_partial_files

pytest.importorskip("PyQt5.QtWidgets")
pytest.importorskip("pytestqt")

from PyQt5.QtCore import Qt  # noqa: E402

from objecttracker.gui.app import MainWindow, format_status  # noqa: E402
from objecttracker.gui.render import draw_tracks, scaled  # noqa: E402
from objecttracker.gui.views import bgr_to_qimage  # noqa: E402
from objecttracker.gui.worker import Status  # noqa: E402
from objecttracker.network.base import Detector  # noqa: E402
from objecttracker.pipeline.config import Config, load_config  # noqa: E402
from objecttracker.pipeline.runner import build_detector  # noqa: E402

PIPELINE_THREADS = ("camera", "network", "tracker", "gui-pipeline")
STATUS_RE = re.compile(
    r"network (?P<net>[\d.]+) FPS \| tracker (?P<trk>[\d.]+) FPS \| pipeline "
    r"(?P<pipe>[\d.]+) FPS \| regime (?P<regime>\w+) \| buffer (?P<buffer>\d+) \| "
    r"dropped (?P<dropped>\d+) \| detections (?P<det>\d+) \| frame (?P<frame>\d+)/"
    r"(?P<total>\d+|\?) \| (?P<state>.+)")


#: A test that opens a real X window on a virtual screen.
needs_xvfb = pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="xvfb-run not "
                                "installed (Debian package xvfb; scripts/setup.sh installs "
                                "it as root)")


def without_display() -> dict[str, str]:
    """This process's environment with no display and no Qt platform chosen: what a
    child process sees on a machine without a screen (or, under ``xvfb-run``, the
    virtual one)."""
    return {k: v for k, v in os.environ.items()
            if k not in ("DISPLAY", "WAYLAND_DISPLAY", "QT_QPA_PLATFORM")}


def make_config(source: Path, model: Path, out: Path, **overrides):
    values = {"Source.Path": str(source), "Network.Model": str(model),
              "Logger.Path": str(out), "Tracker.Regime.Enabled": False}
    values.update({key.replace("_", "."): value for key, value in overrides.items()})
    return load_config(None).with_overrides(values, origin="test")


class Recorder:
    """An extra sink (worker thread): every result's index, source, IDs, and a checksum
    of its frame, to check later that the GUI never drew on a pipeline frame."""

    def __init__(self) -> None:
        self.rows: list[tuple[int, str, list[int]]] = []
        self.buffer_lens: dict[int, int] = {}  # frame index -> the result's buffer_len
        self.frames: list[tuple[object, int]] = []

    def __call__(self, result) -> None:
        self.buffer_lens[result.index] = result.buffer_len
        self.rows.append((result.index, result.source, [o.id for o in result.objects]))
        if result.image is not None and len(self.frames) < 200:
            self.frames.append((result.image, zlib.crc32(result.image.tobytes())))

    def untouched(self) -> bool:
        return all(zlib.crc32(image.tobytes()) == crc for image, crc in self.frames)

    def runs(self) -> list[list[int]]:
        """The recorded frame indices, split where a run began again (an index not
        above the one before)."""
        runs: list[list[int]] = []
        for index, _, _ in self.rows:
            if not runs or index <= runs[-1][-1]:
                runs.append([])
            runs[-1].append(index)
        return runs


class Gate:
    """Holds the first detection after :meth:`arm` until the test calls :meth:`open`.

    ``factory`` is a ``detector_factory``: the real detector, wrapped.  ``entered`` is
    set when the held detection reaches the gate (``index``: its frame), ``done`` when
    that detection has returned.  The wait is bounded (``HOLD_LIMIT``) so a broken run
    cannot hang the suite; ``timed_out`` then says the test never opened the gate.
    """

    HOLD_LIMIT = 30.0

    def __init__(self) -> None:
        self.armed = threading.Event()
        self.entered = threading.Event()
        self.released = threading.Event()
        self.done = threading.Event()
        self.index: int | None = None
        self.thread: str | None = None  # the thread the held detection ran on
        self.timed_out = False

    def arm(self) -> None:
        self.armed.set()

    def open(self) -> None:
        self.released.set()

    def factory(self, config) -> Detector:
        gate = self

        class Gated(Detector):
            def __init__(self, inner: Detector) -> None:
                self.inner = inner

            def detect(self, frame, frame_index=None):
                if not gate.armed.is_set() or gate.entered.is_set():
                    return self.inner.detect(frame, frame_index)
                gate.index, gate.thread = frame_index, threading.current_thread().name
                gate.entered.set()
                gate.timed_out = not gate.released.wait(gate.HOLD_LIMIT)
                try:
                    return self.inner.detect(frame, frame_index)
                finally:
                    gate.done.set()

            def close(self) -> None:
                self.inner.close()

        return Gated(build_detector(config))


class HoldAt:
    """A sink that blocks the pipeline's output at frame ``index`` until released, so
    the window's status line can be read while that frame is the latest result."""

    def __init__(self, index: int | None = None) -> None:
        self.index = index
        self.reached = threading.Event()
        self.released = threading.Event()

    def __call__(self, result) -> None:
        if self.index is not None and result.index == self.index:
            self.reached.set()
            self.released.wait(Gate.HOLD_LIMIT)


def camera_index(window: MainWindow) -> int:
    """The index of the newest frame the camera thread has read (0: none yet)."""
    camera = window.worker.mailbox.snapshot().camera
    return camera.index if camera else 0


def pipeline_threads() -> list[str]:
    return [t.name for t in threading.enumerate() if t.name in PIPELINE_THREADS]


@pytest.fixture
def open_window(qtbot, tmp_path):
    """Opens a main window with a :class:`Recorder`; closes it after the test (qtbot
    only keeps a weak reference, and a window deleted unclosed would leave its
    pipeline running) and checks that no pipeline thread is left.  The recent sources
    go to a file of the test's."""
    windows: list[MainWindow] = []

    def factory(config, sinks=(), **kwargs) -> tuple[MainWindow, Recorder]:
        recorder = Recorder()
        kwargs.setdefault("settings_file", tmp_path / "gui-settings.ini")
        window = MainWindow(config, extra_sinks=[recorder, *sinks], **kwargs)
        qtbot.addWidget(window)
        windows.append(window)
        window.show()
        return window, recorder

    yield factory
    for window in windows:
        window.close()
    assert pipeline_threads() == []


def status_figures(window: MainWindow) -> dict[str, str] | None:
    match = STATUS_RE.fullmatch(window.status_label.text())
    return match.groupdict() if match else None


# -- pieces -------------------------------------------------------------------------

def test_qimage_is_an_owned_copy_with_the_row_stride() -> None:
    rng = np.random.default_rng(1)
    big = rng.integers(0, 256, (37, 700, 3), dtype=np.uint8)
    frame = big[:, 3:644]  # 641 px wide, not contiguous: rows are 2100 bytes apart
    expected = frame.copy()
    image = bgr_to_qimage(frame)
    assert (image.width(), image.height()) == (641, 37)
    assert image.bytesPerLine() % 4 == 0
    big[:] = 0  # the QImage must not point into the array
    del big, frame
    for x, y in ((0, 0), (640, 0), (0, 36), (640, 36), (321, 17)):
        b, g, r = expected[y, x]
        color = image.pixelColor(x, y)
        assert (color.red(), color.green(), color.blue()) == (r, g, b), (x, y)


def test_overlays_are_drawn_on_copies() -> None:
    class Obj:
        id, box, label = 3, (10.0, 10.0, 50.0, 80.0), "person"

    frame = np.full((120, 160, 3), 90, np.uint8)
    before = frame.copy()
    same = scaled(frame, (160, 120))
    assert not np.shares_memory(same, frame)
    draw_tracks(same, [Obj()], 1.0)
    draw_tracks(scaled(frame, (80, 60)), [Obj()], 0.5)
    assert np.array_equal(frame, before)
    assert not np.array_equal(same, before)


def test_status_line_format() -> None:
    status = Status("running", 12, 71, 12, 1, 3, 20.5, 30.25, 29.0, "normal", 7)
    figures = STATUS_RE.fullmatch(format_status(status)).groupdict()
    assert figures == {"net": "20.5", "trk": "30.2", "pipe": "29.0", "regime": "normal",
                       "buffer": "7", "dropped": "1", "det": "3", "frame": "12",
                       "total": "71", "state": "running"}


# -- the window on TUD-Campus ---------------------------------------------------------

def test_views_receive_frames_and_keep_aspect_ratio(qtbot, open_window, tud_campus,
                                                    yolox_model, tmp_path) -> None:
    config = make_config(tud_campus, yolox_model, tmp_path / "out")
    window, recorder = open_window(config)
    assert window.settings_panel.model_label.text() == "yolox_nano.onnx"  # the loaded model, by name
    assert window.windowTitle() == "TUD-Campus — objecttracker"
    assert window.settings_panel.tracker_combo.currentData() == ("opencv", "MEDIANFLOW")
    qtbot.waitUntil(lambda: not window.worker.alive, timeout=60_000)
    views = window.views
    qtbot.waitUntil(lambda: views["input"].last_index == 71  # the last snapshot is shown
                    and views["output"].last_index == 71
                    and (status_figures(window) or {}).get("state", "").startswith("finished"),
                    timeout=10_000)
    for name, view in views.items():
        assert view.frames_shown > 0, name
    assert views["input"].last_index == 71
    assert views["output"].last_index == 71
    assert views["network"].last_index in [i for i, src, _ in recorder.rows if src == "network"]
    assert views["tracker"].last_index in [i for i, src, _ in recorder.rows if src == "tracker"]
    assert len(recorder.rows) == 71  # every pipeline frame reached the sinks
    assert recorder.untouched()  # nothing was drawn on the pipeline's frames

    def fits(view) -> bool:
        rect = view.canvas.image_rect()
        return (rect.width() > 0 and abs(rect.width() / rect.height() - 640 / 480) < 0.02
                and rect.width() <= view.canvas.width()
                and rect.height() <= view.canvas.height())

    for size in ((1000, 900), (1300, 520)):
        before = {name: view.canvas.size() for name, view in views.items()}
        window.resize(*size)
        # The new layout has reached every view (each canvas changed size; the window
        # may keep a minimum size) and the pictures were rescaled to it.
        qtbot.waitUntil(lambda: all(view.canvas.size() != before[name] and fits(view)
                                    for name, view in views.items()), timeout=10_000)
        for name, view in views.items():
            rect = view.canvas.image_rect()
            assert rect.width() > 0 and abs(rect.width() / rect.height() - 640 / 480) < 0.02, \
                (name, size, rect)
            assert rect.width() <= view.canvas.width() and rect.height() <= view.canvas.height()
    figures = status_figures(window)
    assert figures and figures["state"] == "finished (end_of_stream)"
    assert figures["frame"] == "71" and figures["total"] == "71"


def test_continuous_off_no_detections_while_frames_flow(qtbot, open_window, tud_campus, yolox_model,
                                                        tmp_path) -> None:
    config = make_config(tud_campus, yolox_model, tmp_path / "out", Source_Fps=15,
                         Source_MaxFrames=40)
    window, recorder = open_window(config, realtime=True, continuous=False)
    assert not window.continuous_button.isChecked()
    qtbot.waitUntil(lambda: (window.output_view.last_index or 0) >= 12, timeout=30_000)
    assert window.worker.mailbox.detections == 0
    assert window.network_view.frames_shown == 0
    assert window.input_view.frames_shown > 0 and window.tracker_view.frames_shown > 0
    sources = [src for _, src, _ in recorder.rows]
    assert "tracker" in sources and set(sources) <= {"tracker", "dropped"}  # (a busy machine)
    qtbot.mouseClick(window.continuous_button, Qt.LeftButton)  # back on: detections resume
    assert window.worker.continuous
    qtbot.waitUntil(lambda: window.worker.mailbox.detections > 0, timeout=30_000)
    qtbot.waitUntil(lambda: window.network_view.frames_shown > 0, timeout=10_000)


def test_run_now_triggers_exactly_one_detection(qtbot, open_window, tud_campus, yolox_model,
                                                tmp_path) -> None:
    """*Run now* runs one detection, on a frame after the click, and the tracks carry on
    from it.  The click returns while that detection is still held at a gate: a GUI
    thread that waited for the detection would only get back from the click once the
    gate gave up (``Gate.HOLD_LIMIT``), with the detection done."""
    config = make_config(tud_campus, yolox_model, tmp_path / "out", Source_Fps=15,
                         Source_MaxFrames=45)
    gate = Gate()
    window, recorder = open_window(config, realtime=True, continuous=False,
                                   detector_factory=gate.factory)
    try:
        qtbot.waitUntil(lambda: len(recorder.rows) >= 6, timeout=30_000)
        assert window.worker.mailbox.detections == 0
        gate.arm()
        qtbot.mouseClick(window.run_now_button, Qt.LeftButton)
        assert not gate.done.is_set() and not gate.timed_out  # the click did not wait
        qtbot.waitUntil(gate.entered.is_set, timeout=30_000)
        assert window.worker.mailbox.detections == 0
    finally:
        gate.open()
    qtbot.waitUntil(lambda: not window.worker.alive, timeout=60_000)
    assert not gate.timed_out and gate.thread == "network"
    assert window.worker.mailbox.detections == 1
    keyed = [n for n, (_, src, _) in enumerate(recorder.rows) if src == "network"]
    assert len(keyed) == 1
    key_index, _, key_ids = recorder.rows[keyed[0]]
    assert key_index == gate.index
    assert key_index > 6 and key_ids  # on a frame after the click, people found
    following = [row for row in recorder.rows[keyed[0] + 1:] if row[1] != "dropped"][:5]
    assert len(following) == 5
    for index, source, ids in following:  # the tracks carry on from that detection
        assert source == "tracker" and ids and set(ids) <= set(key_ids), (index, ids)
    assert all(not ids for _, _, ids in recorder.rows[:keyed[0]])
    summary = yaml.safe_load((tmp_path / "out" / "summary.yml").read_text())
    assert summary["detections_run"] == 1


def test_status_line_shows_running_figures(qtbot, open_window, tud_campus, yolox_model,
                                           tmp_path) -> None:
    """While the run goes on, the status line shows the latest result's figures; its
    *buffer* is that result's ``buffer_len``.  The order of events makes the figure
    known: one detection (*Run now*) is held at a gate until the camera has put
    ``BEHIND`` more frames into the buffer, so the key frame leaves the buffer with at
    least ``BEHIND`` frames behind it, and the output is then held at that frame while
    the status line is read.  Catches a status line that shows another count (or none)
    as *buffer*, or figures of another frame than the one it names."""
    behind = 4
    config = make_config(tud_campus, yolox_model, tmp_path / "out", Source_Fps=15,
                         Source_MaxFrames=40)
    gate, hold = Gate(), HoldAt()
    window, recorder = open_window(config, realtime=True, continuous=False,
                                   detector_factory=gate.factory, sinks=[hold])
    try:
        qtbot.waitUntil(lambda: len(recorder.rows) >= 10, timeout=30_000)
        gate.arm()
        window.run_now()
        qtbot.waitUntil(gate.entered.is_set, timeout=30_000)
        key = hold.index = gate.index
        # Frame key + behind + 1 read: frames key+1 .. key+behind are in the buffer.
        qtbot.waitUntil(lambda: camera_index(window) > key + behind, timeout=30_000)
        gate.open()
        qtbot.waitUntil(hold.reached.is_set, timeout=30_000)
        qtbot.waitUntil(lambda: (status_figures(window) or {}).get("frame") == str(key),
                        timeout=30_000)
        figures = status_figures(window)
    finally:
        gate.open()
        hold.released.set()
    assert figures["state"] == "running" and figures["total"] == "40"
    assert figures["det"] == "1" and float(figures["net"]) > 0
    assert int(figures["buffer"]) == recorder.buffer_lens[key] >= behind
    # Rates over the last 2 s: the held frame arrived just before the read, so > 0.
    assert float(figures["pipe"]) > 0 and float(figures["trk"]) > 0
    assert figures["regime"] == "normal" and figures["dropped"] == "0"
    assert [src for i, src, _ in recorder.rows if i == key] == ["network"]


def test_closing_stops_every_thread_and_writes_the_logs(qtbot, open_window, tud_campus, yolox_model,
                                                        tmp_path) -> None:
    out = tmp_path / "out"
    config = make_config(tud_campus, yolox_model, out, Source_Fps=15)
    window, recorder = open_window(config, realtime=True)
    qtbot.waitUntil(lambda: len(recorder.rows) >= 5, timeout=30_000)
    assert sorted(pipeline_threads()) == sorted(PIPELINE_THREADS)
    window.close()
    assert pipeline_threads() == []
    summary = yaml.safe_load((out / "summary.yml").read_text())
    assert summary["end_reason"] == "stopped"
    assert summary["frames_out"] == len(recorder.rows) >= 5
    assert len(list((out / "frames").glob("*.yml"))) == summary["frames_out"]
    assert (out / "results.txt").exists() and not (out / "results.txt.part").exists()
    assert window.exit_status == 0


def test_a_tracker_choice_continues_the_run_and_a_bad_source_is_shown(
        qtbot, open_window, tud_campus, yolox_model, tmp_path) -> None:
    """Another tracker applies from the next frame: the same worker, run and output go
    on (no frame written twice, none missing); another source starts a new run."""
    config = make_config(tud_campus, yolox_model, tmp_path / "out", Source_Fps=15)
    window, recorder = open_window(config, realtime=True)
    qtbot.waitUntil(lambda: len(recorder.rows) >= 3, timeout=30_000)
    first = window.worker
    combo = window.settings_panel.tracker_combo
    index = combo.findText("KCF (opencv)")
    assert index >= 0 and combo.currentText() == "MEDIANFLOW (opencv)"
    combo.setCurrentIndex(index)
    combo.activated.emit(index)  # returns at once; applies from the next frame read
    assert window.config["Tracker.Type"] == "KCF"
    qtbot.waitUntil(lambda: (first.mailbox.snapshot().config or config)["Tracker.Type"]
                    == "KCF", timeout=30_000)
    count = len(recorder.rows)
    qtbot.waitUntil(lambda: len(recorder.rows) >= count + 3, timeout=30_000)
    assert window.worker is first and first.alive and window.runs_started == 1
    qtbot.waitUntil(lambda: not first.alive, timeout=60_000)
    assert [row[0] for row in recorder.rows] == list(range(1, 72))
    summary = yaml.safe_load((tmp_path / "out" / "summary.yml").read_text())
    assert summary["frames_out"] == 71 and summary["end_reason"] == "end_of_stream"
    [change] = summary["settings_changes"]
    assert change["set"] == {"Tracker.Type": "KCF"} and 3 < change["frame"] <= 71
    assert summary["config"]["Tracker"]["Type"] == "KCF"
    # A source that cannot be opened is shown in the window; nothing crashes.
    window.open_source(str(tmp_path / "missing.avi"))
    qtbot.waitUntil(lambda: window.runs_started == 2 and not window.worker.alive,
                    timeout=10_000)
    qtbot.waitUntil(lambda: window.error_label.isVisible(), timeout=5_000)
    assert "missing.avi" in window.error_label.text()
    assert window.frame_label.text() == "frame 0" and window.frame_slider.maximum() == 1
    assert pipeline_threads() == []


# -- the command line ---------------------------------------------------------------

HEADLESS_SCRIPT = textwrap.dedent("""
    import json, os, sys
    sys.path.insert(0, sys.argv[1])
    import objecttracker
    common = ["--source", sys.argv[2], "--set", "Network.Model=" + sys.argv[3],
              "--set", "Source.MaxFrames=3"]
    report = {}
    os.environ["DISPLAY"] = ":0"  # a display, but --no-gui
    report["no_gui"] = objecttracker.main(["--no-gui", "--output", sys.argv[4] + "/a", *common])
    os.environ.pop("DISPLAY")  # GUI.Enabled but no display
    report["no_display"] = objecttracker.main(["--output", sys.argv[4] + "/b", *common])
    os.environ["DISPLAY"] = ":987"  # a display nobody serves
    report["stale_display"] = objecttracker.main(["--output", sys.argv[4] + "/c", *common])
    report["qt_modules"] = sorted(m for m in sys.modules
                                  if m.split(".")[0] in ("PyQt5", "sip", "gui"))
    print(json.dumps(report))
""")


def test_headless_runs_import_nothing_from_qt(tud_campus, yolox_model, tmp_path) -> None:
    env = without_display()
    proc = subprocess.run(
        [sys.executable, "-c", HEADLESS_SCRIPT, str(REPO_ROOT), str(tud_campus),
         str(yolox_model), str(tmp_path)],
        cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report == {"no_gui": 0, "no_display": 0, "stale_display": 0, "qt_modules": []}
    assert "cannot connect to the display; running headless" in proc.stderr
    for run in "abc":
        assert yaml.safe_load((tmp_path / run / "summary.yml").read_text())["frames_out"] == 3


def png_text(path: Path) -> dict[str, str]:
    """The text chunks (tEXt, zTXt, iTXt) of a PNG file."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    texts, pos = {}, 8
    while pos < len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        pos += 12 + length
        if kind == b"tEXt":
            key, _, value = body.partition(b"\0")
            texts[key.decode("latin-1")] = value.decode("latin-1")
        elif kind == b"zTXt":
            key, _, rest = body.partition(b"\0")
            texts[key.decode("latin-1")] = zlib.decompress(rest[1:]).decode("latin-1")
        elif kind == b"iTXt":
            key, _, rest = body.partition(b"\0")
            compressed, rest = rest[0], rest[2:]
            _, _, rest = rest.partition(b"\0")  # language tag
            _, _, value = rest.partition(b"\0")  # translated keyword
            texts[key.decode("utf-8")] = (zlib.decompress(value) if compressed
                                          else value).decode("utf-8")
    return texts


XVFB_DRIVER = textwrap.dedent("""
    import json, os, signal, subprocess, sys, time
    script, out, model, video = sys.argv[1:5]
    env = dict(os.environ)
    env.pop("QT_QPA_PLATFORM", None)  # the real X server (xcb)
    base = [sys.executable, script, "--set", "Network.Model=" + model]
    report = {"display": os.environ.get("DISPLAY")}
    bad = subprocess.run(base + ["--source", out + "/missing.avi", "--output", out + "/bad"],
                         env=env, capture_output=True, text=True, timeout=60)
    report["bad"] = [bad.returncode, bad.stderr]
    shot = subprocess.run(base + ["--source", video, "--output", out + "/run",
                                  "--quit-after", "5", "--screenshot", out + "/gui.png"],
                          env=env, capture_output=True, text=True, timeout=120)
    report["shot"] = [shot.returncode, shot.stderr]
    term = subprocess.Popen(base + ["--source", video, "--output", out + "/term"],
                            env=env, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not os.path.exists(out + "/term/frames/000003.yml"):
        time.sleep(0.1)
    term.send_signal(signal.SIGTERM)
    report["term"] = [term.wait(timeout=60), term.stderr.read()]
    print(json.dumps(report))
""")


@needs_xvfb
def test_real_window_under_xvfb(yolox_model, tmp_path) -> None:
    video = demo_video()
    env = without_display()
    proc = subprocess.run(
        ["xvfb-run", "-a", "-s", "-screen 0 1400x1000x24", sys.executable, "-c", XVFB_DRIVER,
         str(REPO_ROOT / "objecttracker.py"), str(tmp_path), str(yolox_model), str(video)],
        cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["display"]
    # Bad input: exit 2, one line, before any window opens.
    status, stderr = report["bad"]
    lines = [line for line in stderr.splitlines() if line.strip() and "XDG_RUNTIME" not in line]
    assert status == 2 and len(lines) == 1 and "missing.avi" in lines[0], stderr
    # --quit-after / --screenshot: the window ran, was grabbed, closed, logs written.
    status, stderr = report["shot"]
    assert status == 0, stderr
    assert "screenshot saved to" in stderr and "end: stopped" in stderr, stderr
    summary = yaml.safe_load((tmp_path / "run" / "summary.yml").read_text())
    assert summary["end_reason"] == "stopped" and summary["frames_out"] > 0
    shot = tmp_path / "gui.png"
    import cv2

    image = cv2.imread(str(shot))
    assert image is not None and image.shape[1] >= 800 and image.shape[0] >= 600
    rects = json.loads(png_text(shot)["objecttracker-views"])
    assert set(rects) == {"input", "output", "network", "tracker"}
    for name, (x, y, w, h) in rects.items():
        assert w >= 200 and h >= 150, (name, rects[name])
        area = image[y:y + h, x:x + w]
        assert area.std() > 20, (name, float(area.std()))  # a picture, not a blank area
    # SIGTERM: the window closes, the logs are written, exit 143.
    status, stderr = report["term"]
    assert status == 143, stderr
    summary = yaml.safe_load((tmp_path / "term" / "summary.yml").read_text())
    assert summary["end_reason"] == "terminated"


SIGNAL_DURING_BUILD = textwrap.dedent("""
    import os, signal, sys
    sys.path.insert(0, sys.argv[1])
    import objecttracker
    from objecttracker.gui import app
    build = app.MainWindow.__init__
    def build_then_signal(self, *args, **kwargs):
        build(self, *args, **kwargs)
        os.kill(os.getpid(), signal.SIGTERM)  # the window's own handler is not in yet
    app.MainWindow.__init__ = build_then_signal
    sys.exit(objecttracker.main(sys.argv[2:]))
""")


@needs_xvfb
def test_a_signal_while_the_window_is_built_closes_it(tmp_path, tud_campus, yolox_model):
    """SIGTERM after the run started but before the window's handler was installed (a
    loaded machine builds the window slowly): the command's handler recorded it, and the
    window closes on its first tick with the logs written and status 143 instead of
    running on unstopped."""
    out = tmp_path / "out"
    env = without_display()
    proc = subprocess.run(
        ["xvfb-run", "-a", sys.executable, "-c", SIGNAL_DURING_BUILD, str(REPO_ROOT),
         "--source", str(tud_campus), "--output", str(out),
         "--set", f"Network.Model={yolox_model}"],
        cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 143, proc.stderr
    summary = yaml.safe_load((out / "summary.yml").read_text())
    assert summary["end_reason"] == "terminated"


# -- the controls of issue 14 ---------------------------------------------------------

def newest(window: MainWindow) -> tuple[int, int]:
    """(input frame, output frame) of the window's newest snapshot (0: none)."""
    snap = window.worker.mailbox.snapshot()
    return (snap.camera.index if snap.camera else 0,
            snap.latest.index if snap.latest else 0)


def settle(qtbot, window: MainWindow) -> tuple[int, int]:
    """Wait until the output has caught up with the input (paused source, pipeline
    idle) and return the pair."""
    qtbot.waitUntil(lambda: newest(window)[0] > 0 and newest(window)[0] == newest(window)[1],
                    timeout=30_000)
    return newest(window)


def test_detection_off_keeps_the_tracks_to_the_end(qtbot, open_window, tud_campus, yolox_model,
                                                   tmp_path) -> None:
    """Detection off, one Run now on the first frame: the visual trackers keep every
    person they still hold for the whole rest of TUD-Campus (71 frames, far more than
    ``Tracker.MaxAge`` 30), with the IDs of that detection."""
    config = make_config(tud_campus, yolox_model, tmp_path / "out", Tracker_Type="MEDIANFLOW")
    window, recorder = open_window(config, continuous=False)
    assert window.continuous_button.text() == "Run continuous"
    assert not window.continuous_button.isChecked()
    window.run_now()
    qtbot.waitUntil(lambda: not window.worker.alive, timeout=60_000)
    rows = [row for row in recorder.rows if row[1] != "dropped"]
    assert [src for _, src, _ in rows].count("network") == 1 and rows[0][1] == "network"
    first_ids = set(rows[0][2])
    assert len(first_ids) >= 4
    last_index, _, last_ids = rows[-1]
    assert last_index == 71
    assert last_ids and set(last_ids) <= first_ids  # still tracked, under the same IDs
    assert len(last_ids) >= len(first_ids) // 2, (first_ids, last_ids)


def test_run_now_shows_its_objects_on_the_frame_it_detects(qtbot, open_window, tud_campus,
                                                           yolox_model, tmp_path) -> None:
    """No track yet (detection off from the start), source paused: one Run now and one
    step; that very frame's result has the people (``MinHits`` does not delay them)."""
    config = make_config(tud_campus, yolox_model, tmp_path / "out")
    window, recorder = open_window(config, continuous=False)
    window.toggle_pause()
    before, _ = settle(qtbot, window)
    assert all(not ids for _, _, ids in recorder.rows)
    window.run_now()
    window.step()
    qtbot.waitUntil(lambda: newest(window) == (before + 1, before + 1), timeout=30_000)
    index, source, ids = recorder.rows[-1]
    assert (index, source) == (before + 1, "network") and len(ids) >= 4


def test_pause_holds_and_step_advances_one_frame(qtbot, open_window, tud_campus, yolox_model,
                                                 tmp_path) -> None:
    config = make_config(tud_campus, yolox_model, tmp_path / "out")
    window, recorder = open_window(config)
    qtbot.mouseClick(window.play_button, Qt.LeftButton)
    assert window.play_button.text() == "Play" and window.worker.paused
    held = settle(qtbot, window)
    count = len(recorder.rows)
    qtbot.wait(1000)  # a second paused: nothing moves
    assert newest(window) == held and len(recorder.rows) == count
    assert window.frame_label.text() == f"frame {held[0]}"
    qtbot.mouseClick(window.step_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: newest(window) == (held[0] + 1, held[0] + 1), timeout=30_000)
    qtbot.wait(300)
    assert newest(window) == (held[0] + 1, held[0] + 1) and len(recorder.rows) == count + 1
    assert recorder.rows[-1][0] == held[0] + 1
    window.toggle_pause()  # play on to the end
    qtbot.waitUntil(lambda: not window.worker.alive, timeout=60_000)
    assert recorder.rows[-1][0] == 71 and [r[0] for r in recorder.rows] == list(range(1, 72))


def test_seek_lands_on_the_requested_frame(qtbot, open_window, tud_campus, yolox_model,
                                           tmp_path) -> None:
    """Paused, seek to frame 40: the run restarts there, still paused, showing frame 40
    first; played on, it writes frames 40..71 under their own numbers."""
    out = tmp_path / "out"
    config = make_config(tud_campus, yolox_model, out)
    window, recorder = open_window(config)
    window.toggle_pause()
    settle(qtbot, window)
    first = window.worker
    window.seek(40)
    qtbot.waitUntil(lambda: window.worker is not first, timeout=30_000)
    assert not first.alive and window.worker.paused
    assert settle(qtbot, window) == (40, 40)
    qtbot.waitUntil(lambda: window.frame_slider.value() == 40, timeout=10_000)
    assert window.frame_slider.maximum() == 71 and window.frame_label.text() == "frame 40"
    window.toggle_pause()
    qtbot.waitUntil(lambda: not window.worker.alive, timeout=60_000)
    summary = yaml.safe_load((out / "summary.yml").read_text())
    assert summary["frames_out"] == 32
    frames = sorted(int(p.stem) for p in (out / "frames").glob("*.yml"))
    assert frames == list(range(40, 72))
    rows = [line.split(",")[0] for line in (out / "results.txt").read_text().splitlines()]
    assert min(map(int, rows)) >= 40


def test_settings_take_effect_from_the_next_frame(qtbot, open_window, tud_campus, yolox_model,
                                                  tmp_path) -> None:
    """Interval 2 and confidence 0.5 from the settings panel while paused, through the
    spin boxes' arrow keys: the same run goes on, detecting on every 2nd frame from the
    next one and keeping no detection under 0.5; the panel shows the running values."""
    config = make_config(tud_campus, yolox_model, tmp_path / "out")
    window, recorder = open_window(config)
    qtbot.mouseClick(window.play_button, Qt.LeftButton)
    held, _ = settle(qtbot, window)
    panel = window.settings_panel
    assert panel.interval_spin.value() == 4
    panel.interval_spin.setFocus()
    for _ in range(2):
        qtbot.keyClick(panel.interval_spin, Qt.Key_Down)  # 4 -> 2, applied once settled
    panel.confidence_spin.setFocus()
    while round(panel.confidence_spin.value(), 2) < 0.5:
        qtbot.keyClick(panel.confidence_spin, Qt.Key_Up)
    snapshot = window.worker.mailbox.snapshot
    qtbot.waitUntil(lambda: window.config["Network.Confidence"] == 0.5
                    and (snapshot().config or config)["Network.Confidence"] == 0.5,
                    timeout=30_000)
    assert window.config["Tracker.Interval"] == 2 and window.runs_started == 1
    assert panel.interval_spin.value() == 2 and panel.confidence_spin.value() == 0.5
    assert "Network.Confidence" in panel.confidence_spin.toolTip()
    window.toggle_pause()
    qtbot.waitUntil(lambda: not window.worker.alive, timeout=60_000)
    assert [row[0] for row in recorder.rows] == list(range(1, 72))
    summary = window.worker.summary
    changes = summary["settings_changes"]
    first = changes[-1]["frame"]
    assert first == held + 1  # paused: the next frame the camera reads
    keyed = [i for i, src, _ in recorder.rows if src == "network" and i >= first]
    assert keyed[:4] == [first, first + 2, first + 4, first + 6]
    assert summary["config"]["Network"]["Confidence"] == 0.5
    snap = window.worker.mailbox.snapshot()
    assert snap.network is not None and all(d.score >= 0.5 for d in snap.network.detections)


def held_in_a_detection(qtbot, open_window, config: Config) -> tuple[Any, Gate]:
    """A window whose run is stuck in its first detection (held at the returned gate)."""
    gate = Gate()
    gate.arm()
    window, _ = open_window(config, detector_factory=gate.factory)
    qtbot.waitUntil(gate.entered.is_set, timeout=30_000)
    return window, gate


def test_a_restart_while_stopping_never_runs_two_pipelines(qtbot, open_window, tud_campus,
                                                           yolox_model, tmp_path) -> None:
    """The old run is stuck in a detection (held at a gate): restarts asked for meanwhile
    wait for it (one worker thread at any time, the GUI thread never blocked), then the
    last one starts."""
    config = make_config(tud_campus, yolox_model, tmp_path / "out")
    window, gate = held_in_a_detection(qtbot, open_window, config)
    first = window.worker
    try:
        assert window.restart({"Tracker.Type": "KCF"})  # returns at once
        assert window.restart({"Tracker.Type": "MOSSE"})
        for _ in range(5):
            qtbot.wait(100)
            assert window.worker is first and first.alive and window.runs_started == 1
            assert [t.name for t in threading.enumerate()].count("gui-pipeline") == 1
        assert "stopping" in window.status_label.text()
    finally:
        gate.open()
    qtbot.waitUntil(lambda: window.runs_started == 2, timeout=30_000)
    assert not first.alive and window.config["Tracker.Type"] == "MOSSE"
    assert [t.name for t in threading.enumerate()].count("gui-pipeline") == 1


def test_a_restart_with_settings_a_run_would_refuse_changes_nothing(
        qtbot, open_window, tud_campus, yolox_model, tmp_path) -> None:
    """A restart checks its settings as a change does (a tracker of the other library,
    a motion-only tracker dropping tracks between detections): refused with the reason,
    the running run and its settings untouched."""
    config = make_config(tud_campus, yolox_model, tmp_path / "out")
    window, gate = held_in_a_detection(qtbot, open_window, config)
    first = window.worker
    try:
        for overrides, reason in (({"Tracker.Lib": "dlib", "Tracker.Type": "KCF"}, "KCF"),
                                  ({"Tracker.Type": "NONE", "Tracker.MaxAge": 1}, "MaxAge")):
            assert not window.restart(overrides)
            assert window.error_label.isVisible() and reason in window.error_label.text()
            assert window.config["Tracker.Type"] == config["Tracker.Type"]
            assert not window.controller.stopping and window.worker is first
    finally:
        gate.open()
    assert window.runs_started == 1 and first.alive


def test_a_failure_on_the_finish_path_shows_failed(qtbot, open_window, tud_campus, yolox_model,
                                                  tmp_path, monkeypatch) -> None:
    """Any exception while the worker finishes the run (not only OSError) ends in a
    visible failed state, never a window that says running."""
    from objecttracker.logger.writers import RunWriter

    def broken_close(self, summary):
        raise ValueError("summary cannot be written")

    monkeypatch.setattr(RunWriter, "close", broken_close)
    config = make_config(tud_campus, yolox_model, tmp_path / "out", Source_MaxFrames=5)
    window, _ = open_window(config)
    qtbot.waitUntil(lambda: not window.worker.alive, timeout=60_000)
    qtbot.waitUntil(lambda: window.error_label.isVisible(), timeout=10_000)
    assert "summary cannot be written" in window.error_label.text()
    assert window.worker.mailbox.snapshot().status.state == "failed"
    assert window.status_label.text().endswith("| failed")


def lingering_worker_threads(monkeypatch: pytest.MonkeyPatch) -> threading.Event:
    """Make every GUI worker thread stay alive after its run has posted its end to the
    mailbox (a loaded machine, stretched), until the returned event is set."""
    from objecttracker.gui.worker import PipelineWorker

    leave = threading.Event()
    run = PipelineWorker._run

    def run_then_linger(self) -> None:
        run(self)
        leave.wait(60)

    monkeypatch.setattr(PipelineWorker, "_run", run_then_linger)
    return leave


def test_the_end_is_shown_while_the_worker_thread_is_still_leaving(
        qtbot, open_window, tud_campus, yolox_model, tmp_path, monkeypatch) -> None:
    """The window learns of the end from the mailbox, which the worker thread fills just
    before it returns: a thread still on its way out (a loaded machine) must not hide
    the error, nor leave the controls on."""
    from objecttracker.logger.writers import RunWriter

    def broken_close(self, summary):
        raise ValueError("summary cannot be written")

    monkeypatch.setattr(RunWriter, "close", broken_close)
    leave = lingering_worker_threads(monkeypatch)
    config = make_config(tud_campus, yolox_model, tmp_path / "out", Source_MaxFrames=5)
    window, _ = open_window(config)
    try:
        qtbot.waitUntil(lambda: window.error_label.isVisible(), timeout=60_000)
        assert window.worker.alive
        assert "summary cannot be written" in window.error_label.text()
        assert not window.stop_button.isEnabled() and not window.run_now_button.isEnabled()
    finally:
        leave.set()
    qtbot.waitUntil(lambda: not window.worker.alive, timeout=10_000)


def test_a_new_source_starts_with_detection_on(qtbot, open_window, tud_campus, yolox_model,
                                               tmp_path) -> None:
    config = make_config(tud_campus, yolox_model, tmp_path / "out", Source_MaxFrames=5)
    window, _ = open_window(config, continuous=False)
    assert window.continuous_button.text() == "Run continuous"
    assert not window.continuous_button.isChecked()
    window.open_source(str(tud_campus))
    assert window.continuous_button.isChecked()
    qtbot.waitUntil(lambda: window.runs_started == 2 and not window.worker.alive,
                    timeout=60_000)
    assert window.worker.mailbox.detections > 0


def test_status_line_readable_at_the_minimum_size(qtbot, open_window, tud_campus, yolox_model,
                                                  tmp_path) -> None:
    """At the window's minimum width the status line wraps instead of being cut off,
    and a stage with nothing to do shows '>1000' instead of a five-digit rate."""
    config = make_config(tud_campus, yolox_model, tmp_path / "out")
    window, _ = open_window(config)
    qtbot.waitUntil(lambda: not window.worker.alive, timeout=60_000)
    window.resize(window.minimumSizeHint())
    qtbot.wait(200)
    label = window.status_label
    assert label.width() <= window.width()
    assert label.heightForWidth(label.width()) <= label.height() + 1  # nothing hidden
    assert "finished (end_of_stream)" in label.text()
    status = Status("running", 1, 10, 1, 0, 0, 0.0, 47926.8, 20.0, "normal", 0)
    assert "tracker >1000 FPS" in format_status(status)


def test_close_labels_do_not_cover_each_other() -> None:
    from objecttracker.core.types import TrackedObject
    from objecttracker.gui.render import _label

    objects = [TrackedObject(i, (100 + 8 * i, 100, 40, 90), 0.9, 0, "person")
               for i in range(1, 5)]
    canvas = np.zeros((300, 400, 3), np.uint8)
    draw_tracks(canvas, objects, 1.0)
    taken: list = []
    rects = [_label(np.zeros((300, 400, 3), np.uint8), f"{o.id} person", 100 + 8 * o.id, 99,
                    (255, 255, 255), taken) for o in objects]
    for i, a in enumerate(rects):
        for b in rects[i + 1:]:
            assert not (a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]), (a, b)


def test_recording_writes_every_output_frame(qtbot, open_window, tud_campus, yolox_model,
                                             tmp_path) -> None:
    """Record from frame 2 to the end: OUTPUT/annotated.mp4 plays back with one frame
    per output frame (70), at the source's size; a snapshot is the annotated frame."""
    import cv2

    from tests.test_gui_recorder import read_back

    out = tmp_path / "out"
    config = make_config(tud_campus, yolox_model, out)
    window, recorder = open_window(config)
    window.toggle_pause()
    assert settle(qtbot, window) == (1, 1)
    qtbot.waitUntil(lambda: window.output_view.source is not None, timeout=10_000)
    shot = window.save_snapshot_now()
    assert shot == out / "snapshots" / "frame_000001.png"
    assert cv2.imread(str(shot)).shape == (480, 640, 3)
    qtbot.mouseClick(window.record_button, Qt.LeftButton)
    assert window.recording.recording and window.record_button.text() == "Recording…"
    window.toggle_pause()
    qtbot.waitUntil(lambda: not window.worker.alive, timeout=60_000)
    qtbot.waitUntil(lambda: window.last_recording is not None, timeout=10_000)
    assert not window.record_button.isChecked()
    info = window.last_recording
    assert info.path == out / "annotated.mp4" and info.frames == 70
    frames = read_back(info.path)
    assert all(frame.shape == (480, 640, 3) for frame in frames)
    assert len(frames) == 70 == len(recorder.rows) - 1
    no_partial_files(out)


def test_timeline_has_one_entry_per_frame(qtbot, open_window, tud_campus, yolox_model,
                                          tmp_path) -> None:
    config = make_config(tud_campus, yolox_model, tmp_path / "out")
    window, recorder = open_window(config)
    qtbot.waitUntil(lambda: not window.worker.alive, timeout=60_000)
    qtbot.waitUntil(lambda: len(window.timeline.entries()) == 71, timeout=10_000)
    entries = window.timeline.entries()
    assert [e.index for e in entries] == list(range(1, 72))
    assert [e.kind for e in entries] == [src for _, src, _ in recorder.rows]
    assert [e.index for e in entries if e.kind == "network"][:3] == [1, 5, 9]
    window.restart({})  # a new run starts a new timeline
    qtbot.waitUntil(lambda: window.runs_started == 2 and not window.worker.alive,
                    timeout=60_000)
    qtbot.waitUntil(lambda: len(window.timeline.entries()) == 71, timeout=10_000)
