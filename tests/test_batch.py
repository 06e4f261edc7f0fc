"""``objecttracker batch``: many sources, one folder each, on the process pool or Ray."""

from __future__ import annotations

import csv
import os
import signal
import time
from pathlib import Path

import pytest

from objecttracker.pipeline.batch import BatchSource, expand_sources, run_batch
from objecttracker.pipeline.config import load_config
from objecttracker.core.errors import UserError
from tests.conftest import demo_video
from tests.test_bad_inputs import folder_state, stderr_lines, write_avi
from tests.test_cli import model_args, read_yaml, run_cli, start_cli

FAST = ["--set", "Tracker.Type=MOSSE", "--set", "Tracker.Scheduler=interval",
        "--set", "Tracker.Interval=4"]


def batch_rows(out: Path) -> dict[str, dict]:
    """``batch.yml``'s rows by source name, after checking ``batch.csv`` agrees."""
    report = read_yaml(out / "batch.yml")
    with open(out / "batch.csv", encoding="utf-8") as handle:
        table = list(csv.DictReader(handle))
    assert [row["name"] for row in table] == [row["name"] for row in report["results"]]
    assert report["sources"] == len(table)
    return {row["name"]: row for row in report["results"]}


def test_sources_expand_from_lists_folders_and_datasets(tmp_path: Path) -> None:
    videos = tmp_path / "videos"
    (videos / "more").mkdir(parents=True)
    for name in ("a.avi", "b.mp4", "notes.txt", "more/a.avi"):
        (videos / name).write_bytes(b"")
    (tmp_path / "extra").mkdir()
    (tmp_path / "extra" / "c.mkv").write_bytes(b"")
    dataset = tmp_path / "MOT" / "train"
    for seq in ("SEQ-01", "SEQ-02"):
        (dataset / seq / "img1").mkdir(parents=True)
    images = tmp_path / "frames"
    images.mkdir()
    (images / "000001.jpg").write_bytes(b"")
    listing = tmp_path / "list.txt"
    listing.write_text("# cameras\n\nextra/c.mkv\nrtsp://cam.local:554/live\n0\n"
                       f"{images}\nvideos/more/a.avi\n")
    sources = expand_sources([str(videos), str(tmp_path / "MOT"), str(listing),
                              str(videos / "b.mp4")])  # given twice: run once
    assert sources == [
        BatchSource("a", str(videos / "a.avi")), BatchSource("b", str(videos / "b.mp4")),
        BatchSource("a-2", str(videos / "more" / "a.avi")),
        BatchSource("SEQ-01", str(dataset / "SEQ-01")),
        BatchSource("SEQ-02", str(dataset / "SEQ-02")),
        BatchSource("c", str(tmp_path / "extra" / "c.mkv")),
        BatchSource("cam.local_554_live", "rtsp://cam.local:554/live"),
        BatchSource("device0", "0"), BatchSource("frames", str(images))]


def test_mixed_sources_report_each_and_fail_the_batch(tmp_path: Path,
                                                      tud_campus: Path) -> None:
    """A missing file and a bad stream are reported with their one line; the good
    video and the MOT folder complete; the batch exits 1 with its report complete."""
    write_avi(tmp_path / "clip.avi", tud_campus, frames=20)
    listing = tmp_path / "sources.lst"
    listing.write_text(f"missing.avi\nrtsp://127.0.0.1:9/x\nclip.avi\n{tud_campus}\n")
    out = tmp_path / "out"
    proc = run_cli("batch", str(listing), "--output", str(out), "--workers", "2",
                   *model_args(), *FAST, "--set", "Source.MaxFrames=20", timeout=180)
    assert proc.returncode == 1, proc.stderr
    lines = stderr_lines(proc)
    assert len(lines) == 5 and "Traceback" not in proc.stderr, proc.stderr
    assert "4 sources (2 succeeded, 2 failed)" in lines[-1], lines[-1]
    rows = batch_rows(out)
    assert rows["missing"]["status"] == 2 and \
        rows["missing"]["line"] == f"error: path does not exist: {tmp_path / 'missing.avi'}"
    assert rows["127.0.0.1_9_x"]["status"] == 2
    assert "cannot open stream rtsp://127.0.0.1:9/x" in rows["127.0.0.1_9_x"]["line"]
    for name in ("clip", "TUD-Campus"):
        assert rows[name]["status"] == 0 and rows[name]["frames_out"] == 20, rows[name]
        assert folder_state(out / name) == "complete"
    assert sorted(p.name for p in out.iterdir()) == \
        ["TUD-Campus", "batch.csv", "batch.yml", "clip"]  # bad input leaves no folder


def test_batch_outputs_equal_single_runs(tmp_path: Path, tud_campus: Path) -> None:
    write_avi(tmp_path / "clip.avi", tud_campus, frames=30)
    sources = [str(tmp_path / "clip.avi"), str(tud_campus)]
    proc = run_cli("batch", *sources, "--output", str(tmp_path / "batch"), "--workers", "2",
                   *model_args(), *FAST, "--set", "Source.MaxFrames=30", timeout=180)
    assert proc.returncode == 0, proc.stderr
    for source, name in zip(sources, ("clip", "TUD-Campus")):
        single = tmp_path / f"single-{name}"
        run = run_cli("--no-gui", "--source", source, "--output", str(single),
                      *model_args(), *FAST, "--set", "Source.MaxFrames=30", timeout=120)
        assert run.returncode == 0, run.stderr
        batch_results = (tmp_path / "batch" / name / "results.txt").read_text()
        assert batch_results and batch_results == (single / "results.txt").read_text()


def test_resume_skips_complete_runs_and_force_reruns(tmp_path: Path, tud_campus: Path) -> None:
    write_avi(tmp_path / "clip.avi", tud_campus, frames=12)
    out = tmp_path / "out"
    args = ["batch", str(tmp_path / "clip.avi"), str(tud_campus), "--output", str(out),
            *model_args(), *FAST, "--set", "Source.MaxFrames=12"]
    assert run_cli(*args, timeout=120).returncode == 0
    stamps = {name: (out / name / "results.txt").stat().st_mtime_ns
              for name in ("clip", "TUD-Campus")}
    again = run_cli(*args, timeout=120)
    assert again.returncode == 0 and "2 skipped" in stderr_lines(again)[-1], again.stderr
    assert {name: row["status"] for name, row in batch_rows(out).items()} == \
        {"clip": "skipped", "TUD-Campus": "skipped"}
    assert stamps == {name: (out / name / "results.txt").stat().st_mtime_ns
                      for name in stamps}
    changed = run_cli(*args, "--set", "Tracker.Interval=2", timeout=120)  # another run
    assert changed.returncode == 0 and "2 succeeded" in stderr_lines(changed)[-1]
    forced = run_cli(*args, "--set", "Tracker.Interval=2", "--force", timeout=120)
    assert forced.returncode == 0 and "2 succeeded" in stderr_lines(forced)[-1]
    assert read_yaml(out / "clip" / "summary.yml")["config"]["Tracker"]["Interval"] == 2


def test_sigint_stops_every_worker_and_keeps_finished_sources(tmp_path: Path,
                                                               tud_campus: Path) -> None:
    """A short source finishes first; SIGINT then stops the long ones in both workers."""
    write_avi(tmp_path / "short.avi", tud_campus, frames=10)
    long_video = demo_video()
    for copy in ("long1", "long2", "long3"):
        os.symlink(long_video, tmp_path / f"{copy}.avi")
    listing = tmp_path / "sources.txt"
    listing.write_text("short.avi\nlong1.avi\nlong2.avi\nlong3.avi\n")
    out = tmp_path / "out"
    proc = start_cli("batch", str(listing), "--output", str(out), "--workers", "2",
                     *model_args(), "--set", "Tracker.Type=CSRT")
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            summary = out / "short" / "summary.yml"
            if summary.exists() and read_yaml(summary)["end_reason"] == "end_of_stream":
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()[1]
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "interrupted" in stderr.splitlines()[-1], stderr
    rows = batch_rows(out)
    assert rows["short"]["status"] == 0 and folder_state(out / "short") == "complete"
    for name in ("long1", "long2", "long3"):
        assert rows[name]["status"] in (130, "not run"), rows[name]
        state = folder_state(out / name)  # untouched: stopped while it started up
        assert state in ("complete", "untouched")
        if state == "complete":
            assert read_yaml(out / name / "summary.yml")["end_reason"] == "interrupted"
    assert sum(rows[n]["status"] == 130 for n in rows) == 2  # both workers were running


def test_ray_batch_equals_the_pool(tmp_path: Path, tud_campus: Path, yolox_model: Path) -> None:
    ray = pytest.importorskip("ray")
    write_avi(tmp_path / "clip.avi", tud_campus, frames=16)
    sources = expand_sources([str(tmp_path / "clip.avi"), str(tud_campus)])
    config = load_config(None).with_overrides({
        "Network.Model": str(yolox_model), "Tracker.Type": "MOSSE",
        "Tracker.Scheduler": "interval", "Source.MaxFrames": 16})
    pool = run_batch(sources, config, tmp_path / "pool", workers=2, progress=False)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        on_ray = run_batch(sources, config, tmp_path / "ray", progress=False)
        # --ship: the model travels with the jobs, the outputs come back as archives
        shipped = run_batch(sources, config, tmp_path / "shipped", ship=True,
                            progress=False)
        with pytest.raises(UserError, match="largest Ray node has 2"):  # never starts
            run_batch(sources, config, tmp_path / "greedy", threads=3, progress=False)
    finally:
        ray.shutdown()
    assert pool.status == on_ray.status == shipped.status == 0
    assert on_ray.backend.startswith("ray") and pool.backend.startswith("process pool")
    for source in sources:
        expected = (tmp_path / "pool" / source.name / "results.txt").read_text()
        for kind in ("ray", "shipped"):
            assert (tmp_path / kind / source.name / "results.txt").read_text() == expected
        assert folder_state(tmp_path / "shipped" / source.name) == "complete"
        summary = read_yaml(tmp_path / "shipped" / source.name / "summary.yml")
        assert summary["config"]["Network"]["Model"] == str(yolox_model)  # not the copy
        assert summary["config"]["Logger"]["Path"] == str(tmp_path / "shipped" / source.name)
    resumed = run_batch(sources, config, tmp_path / "shipped", progress=False)
    assert [r.status for r in resumed.results] == ["skipped", "skipped"]


def test_output_names_never_collide(tmp_path: Path) -> None:
    """A suffixed name must not take a real source's name, nor the batch's report."""
    for folder in ("a", "b", "c", "d"):
        (tmp_path / folder).mkdir()
    paths = [tmp_path / "a" / "foo.avi", tmp_path / "b" / "foo.avi",
             tmp_path / "c" / "foo-2.avi", tmp_path / "d" / "batch.yml.avi"]
    for path in paths:
        path.write_bytes(b"")
    names = [s.name for s in expand_sources([str(p) for p in paths])]
    assert names == ["foo", "foo-2", "foo-2-2", "batch.yml-2"]


def test_resume_does_not_take_another_sources_run(tmp_path: Path, tud_campus: Path) -> None:
    """Folder names follow the order of the sources: given in another order, a folder
    holding the other source's run is not that source's complete run."""
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        write_avi(tmp_path / folder / "clip.avi", tud_campus, frames=6)
    first, second = str(tmp_path / "a" / "clip.avi"), str(tmp_path / "b" / "clip.avi")
    out = tmp_path / "out"
    common = ["--output", str(out), *model_args(), *FAST]
    assert run_cli("batch", first, second, *common, timeout=120).returncode == 0
    swapped = run_cli("batch", second, first, *common, timeout=120)
    assert swapped.returncode == 0 and "2 succeeded" in stderr_lines(swapped)[-1]
    assert read_yaml(out / "clip" / "summary.yml")["config"]["Source"]["Path"] == second


def _dies_on_two(job: int) -> int:
    """A pool job whose worker process dies on job 2 (an out-of-memory kill, say)."""
    if job == 2:
        os._exit(3)
    time.sleep(0.2)
    return job


def test_a_dead_worker_fails_its_jobs_not_the_run(tmp_path: Path) -> None:
    from objecttracker.pipeline.executor import run_jobs

    results = list(run_jobs(_dies_on_two, [1, 2, 3], workers=1,
                            on_error=lambda job, exc: (job, type(exc).__name__)))
    assert (2, "BrokenProcessPool") in results
    assert len(results) == 3 and {r if isinstance(r, int) else r[0] for r in results} == \
        {1, 2, 3}
