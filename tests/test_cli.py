"""The command line, run as a user would: exit statuses, one-line errors, output files."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from objecttracker.core.errors import MAX_LINE_BYTES
from tests.conftest import REPO_ROOT, demo_video, shared_path

SCRIPT = "objecttracker.py"
FRAME_KEYS = ["frame", "timestamp", "source", "regime", "buffer_len", "latency_ms", "objects"]


def cli_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["OPENCV_LOG_LEVEL"] = "ERROR"
    return env


def run_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, SCRIPT, *args], cwd=REPO_ROOT, env=cli_env(),
                          capture_output=True, text=True, timeout=timeout)


def model_args() -> list[str]:
    return ["--set", f"Network.Model={shared_path('models', 'yolox_nano.onnx')}"]


def assert_bad_input(proc: subprocess.CompletedProcess, out: Path, *fragments: str) -> str:
    """Exit 2, exactly one non-empty stderr line without a traceback, no output written."""
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    line = lines[0]
    assert len(line.encode("utf-8", "surrogateescape")) <= MAX_LINE_BYTES, line
    for fragment in fragments:
        assert fragment in line, line
    assert not (out / "results.txt").exists()
    assert not (out / "summary.yml").exists()
    assert not (out / "results.txt.part").exists()
    assert not out.exists() or not any(out.iterdir()), list(out.rglob("*"))
    return line


def read_yaml(path: Path):
    return yaml.safe_load(path.read_text(encoding="utf-8"))


# -- bad input -------------------------------------------------------------------------------

def test_missing_video(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(tmp_path / "missing.avi"), "--output", str(out))
    assert_bad_input(proc, out, "missing.avi")


def test_not_a_video(tmp_path: Path) -> None:
    clip = tmp_path / "clip.avi"
    clip.write_text("this is not a video\n")
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(clip), "--output", str(out))
    assert_bad_input(proc, out, "clip.avi")


def test_empty_image_folder(tmp_path: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(empty), "--output", str(out))
    assert_bad_input(proc, out, str(empty))


def test_missing_model(tmp_path: Path, tud_campus: Path) -> None:
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                   "--set", "Network.Model=/nonexistent.onnx")
    assert_bad_input(proc, out, "/nonexistent.onnx")


def test_unknown_key_on_command_line(tmp_path: Path, tud_campus: Path) -> None:
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                   "--set", "Tracker.Typo=1")
    assert_bad_input(proc, out, "Tracker.Typo", "--set")


def test_unknown_key_in_config_file(tmp_path: Path, tud_campus: Path) -> None:
    config = tmp_path / "mine.yml"
    config.write_text("Tracker:\n  Type: KCF\n  Typo: 1\n")
    out = tmp_path / "out"
    proc = run_cli(str(config), "--no-gui", "--source", str(tud_campus), "--output", str(out))
    assert_bad_input(proc, out, "Tracker.Typo", str(config))


def test_unknown_tracker_type(tmp_path: Path, tud_campus: Path) -> None:
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                   "--set", "Tracker.Type=FOO")
    line = assert_bad_input(proc, out, "FOO")
    assert "KCF" in line  # lists the valid choices


@pytest.mark.parametrize("setting", ["Tracker.Interval=abc", "Network.Confidence=true",
                                     "Source.BufferSize=1", "Source.BufferSize=100000",
                                     "Live.MaxLatency=-1", "Tracker.Scheduler=sometimes"])
def test_bad_value(tmp_path: Path, tud_campus: Path, setting: str) -> None:
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                   "--set", setting)
    assert_bad_input(proc, out, setting.split("=")[0])


def test_malformed_set(tmp_path: Path, tud_campus: Path) -> None:
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                   "--set", "nonsense")
    assert_bad_input(proc, out, "nonsense")


def test_yaml_syntax_error_in_config_file(tmp_path: Path, tud_campus: Path) -> None:
    config = tmp_path / "broken.yml"
    config.write_text("Tracker:\n  Type: [KCF\n  Interval: 4\n")
    out = tmp_path / "out"
    proc = run_cli(str(config), "--no-gui", "--source", str(tud_campus), "--output", str(out))
    assert_bad_input(proc, out, str(config), "YAML")


def test_missing_config_file(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = run_cli(str(tmp_path / "nope.yml"), "--no-gui", "--output", str(out))
    assert_bad_input(proc, out, "nope.yml")


def test_binary_config_file(tmp_path: Path) -> None:
    config = tmp_path / "binary.yml"
    config.write_bytes(b"\xff\xfe\x00\x80garbage")
    out = tmp_path / "out"
    proc = run_cli(str(config), "--no-gui", "--output", str(out))
    assert_bad_input(proc, out, str(config))


def test_source_pattern_is_not_read_as_yaml(tmp_path: Path) -> None:
    """``--source %06d.jpg`` is a path (a printf pattern), not a YAML directive."""
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, str(REPO_ROOT / SCRIPT), "--no-gui",
                           "--source", "%06d.jpg", "--output", str(out)],
                          cwd=tmp_path, env=cli_env(), capture_output=True, text=True,
                          timeout=120)
    line = assert_bad_input(proc, out)
    assert "cannot parse" not in line, line


# -- help -------------------------------------------------------------------------------------

def test_help() -> None:
    proc = run_cli("--help", timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "--set" in proc.stdout and "--realtime" in proc.stdout
    assert "--no-gui" in proc.stdout and "--source" in proc.stdout


# -- good runs -------------------------------------------------------------------------------

def test_short_run_over_tud_campus(tmp_path: Path, tud_campus: Path) -> None:
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                   *model_args(), "--set", "Source.MaxFrames=20",
                   "--set", "Tracker.Scheduler=interval", "--set", "Tracker.Interval=4")
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr

    frames = sorted((out / "frames").iterdir())
    assert [f.name for f in frames] == [f"{i:06d}.yml" for i in range(1, 21)]

    summary = read_yaml(out / "summary.yml")
    assert summary["frames_in"] == summary["frames_out"] == 20
    assert summary["frames_dropped"] == 0
    assert summary["detections_run"] == 5
    assert summary["end_reason"] == "end_of_stream"
    assert summary["config"]["Tracker"]["Interval"] == 4

    rows = (out / "results.txt").read_text().splitlines()
    assert rows, "no tracked objects at all"
    for row in rows:
        fields = row.split(",")
        assert len(fields) == 10, row
        assert 1 <= int(fields[0]) <= 20, row
        assert int(fields[1]) >= 1, row
        float(fields[2]), float(fields[3])
        assert float(fields[4]) > 0 and float(fields[5]) > 0, row
        assert fields[7:] == ["-1", "-1", "-1"], row

    for i, path in enumerate(frames, start=1):
        record = read_yaml(path)
        assert list(record)[:len(FRAME_KEYS)] == FRAME_KEYS, path
        assert record["frame"] == i
        assert record["source"] == ("network" if i % 4 == 1 else "tracker"), (i, record)
        rows_here = [r for r in rows if int(r.split(",")[0]) == i]
        assert len(rows_here) == len(record["objects"]), i
    assert not list(out.rglob("*.tmp")) and not list(out.rglob("*.part"))


def test_rerun_into_same_output_replaces_results(tmp_path: Path, tud_campus: Path) -> None:
    out = tmp_path / "out"
    common = ["--no-gui", "--source", str(tud_campus), "--output", str(out), *model_args()]
    assert run_cli(*common, "--set", "Source.MaxFrames=8").returncode == 0
    proc = run_cli(*common, "--set", "Source.MaxFrames=4")
    assert proc.returncode == 0, proc.stderr
    assert read_yaml(out / "summary.yml")["frames_out"] == 4
    assert max(int(r.split(",")[0]) for r in (out / "results.txt").read_text().splitlines()) <= 4


def live_latency_bound(summary: dict) -> float:
    """Milliseconds a live run's frame may take from the camera to its result, from the
    run's own figures: ``Live.MaxLatency`` (the look-ahead's hold), one frame period,
    and three detections at the detector's measured cost (the key frame's own, one in
    flight before it, one for the machine's noise)."""
    detection_ms = 1000.0 / summary["fps_network"]
    period_ms = 1000.0 / summary["source_fps"]
    return summary["config"]["Live"]["MaxLatency"] + period_ms + 3 * detection_ms


def test_a_live_run_s_first_second_is_as_prompt_as_the_rest(tmp_path: Path,
                                                            tud_campus: Path) -> None:
    """Issue 29, warm start: TUD-Campus replayed as its own 25 fps camera by a fresh
    process (nothing imported or run yet).  Every frame of the first second comes out
    within :func:`live_latency_bound`, which follows from the detector's cost measured
    in the same run.  Cold,
    frames 4-18 came out 130-600 ms late (the first association imports scipy.optimize
    on the tracker thread; the first visual-tracker inits are slow)."""
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(tud_campus), "--realtime",
                   "--output", str(out), *model_args())
    assert proc.returncode == 0, proc.stderr
    summary = read_yaml(out / "summary.yml")
    assert summary["live"] and summary["warmup_seconds"] > 0
    assert summary["frames_out"] == 71
    bound = live_latency_bound(summary)
    frames = [read_yaml(path) for path in sorted((out / "frames").glob("*.yml"))]
    first_second = {f["frame"]: f["latency_ms"] for f in frames[:round(summary["source_fps"])]
                    if f["source"] != "dropped"}
    assert len(first_second) >= 20
    assert max(first_second.values()) <= bound, (round(bound), first_second)


# -- interrupts --------------------------------------------------------------------------------

def hangup_as_in_a_terminal() -> None:
    """In the child: SIGHUP back to its default, as in a shell on a terminal (a test run
    under ``nohup`` would hand the command an ignored SIGHUP, which it keeps ignored)."""
    signal.signal(signal.SIGHUP, signal.SIG_DFL)


def start_cli(*args: str) -> subprocess.Popen:
    """``objecttracker.py ARGS`` started in the background (text pipes)."""
    return subprocess.Popen([sys.executable, SCRIPT, *args], cwd=REPO_ROOT, env=cli_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=hangup_as_in_a_terminal)


def frame_files(out: Path) -> int:
    """Frame files written so far in ``out``."""
    return len(list((out / "frames").glob("[0-9]*.yml"))) if (out / "frames").is_dir() else 0


def signal_after_frames(args: list[str], out: Path, signum: int, frames: int = 3,
                        repeat: int = 1, gap: float = 0.03) -> tuple[int, str]:
    """Run ``objecttracker.py --no-gui --output OUT ARGS`` and send it ``signum`` once it
    has written ``frames`` frame files (``repeat`` times, ``gap`` seconds apart);
    return its exit status and stderr."""
    proc = start_cli("--no-gui", "--output", str(out), *model_args(), *args)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and proc.poll() is None:
            if frame_files(out) >= frames:
                break
            time.sleep(0.02)
        assert proc.poll() is None, f"run ended before the signal: {proc.communicate()[1]}"
        assert frame_files(out) >= frames, "no frames written within 30 s"
        for sent in range(repeat):
            if sent:
                time.sleep(gap)
            proc.send_signal(signum)
        _, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, stderr


@pytest.mark.parametrize("signum, status, reason", [
    (signal.SIGINT, 130, "interrupted"),
    (signal.SIGTERM, 143, "terminated"),
])
def test_signal_mid_run(tmp_path: Path, tud_campus: Path, signum: int, status: int,
                        reason: str) -> None:
    """A signal after 3 frames stops the run cleanly.  The run cannot end first: it
    replays the 71 frames at 2 FPS (``--realtime``), so it lasts at least 35 s,
    whatever the machine, while the signal follows the third frame file (about
    1 s in).  Catches a signal that kills the run, leaves partial files or a summary
    that disagrees with the frames written."""
    out = tmp_path / "out"
    frames_dir = out / "frames"
    returncode, stderr = signal_after_frames(
        ["--source", str(tud_campus), "--realtime", "--set", "Source.Fps=2",
         "--set", "Tracker.Scheduler=every_frame"], out, signum)
    assert returncode == status, stderr
    assert "Traceback" not in stderr

    summary = read_yaml(out / "summary.yml")
    assert summary["end_reason"] == reason
    n_files = len(list(frames_dir.glob("*.yml")))
    assert summary["frames_out"] == n_files
    assert n_files < 71, "the run was not interrupted mid-way"
    assert summary["frames_in"] >= summary["frames_out"]

    text = (out / "results.txt").read_text()
    assert text == "" or text.endswith("\n")
    for row in text.splitlines():
        fields = row.split(",")
        assert len(fields) == 10, row
        assert 1 <= int(fields[0]) <= n_files, row
    assert not list(out.rglob("*.tmp")) and not list(out.rglob("*.part"))
    assert not list(out.rglob(".*"))


# -- acceptance ------------------------------------------------------------------------------

def test_acceptance_pets_video(tmp_path: Path) -> None:
    video = demo_video()
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(video), "--output", str(out), *model_args(),
                   "--set", "Tracker.Scheduler=interval", "--set", "Tracker.Interval=4",
                   "--set", "Logger.FrameFiles=true", timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert len(list((out / "frames").glob("*.yml"))) == 795
    summary = read_yaml(out / "summary.yml")
    assert summary["frames_in"] == summary["frames_out"] == 795
    assert summary["frames_dropped"] == 0
    assert summary["detections_run"] == 199
    assert summary["end_reason"] == "end_of_stream"
    assert (out / "results.txt").stat().st_size > 0
