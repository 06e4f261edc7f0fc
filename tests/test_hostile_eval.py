"""Hostile input to the evaluation and to the schedule replay: malformed ground truth and
results files, empty ones, damaged run folders.

The promise (docs/reliability.md): bad input is exit 2 and one stderr line naming the
file and what is wrong with it (for a text file, its first bad line), no traceback,
nothing written.  An empty ``gt.txt`` or results file is no rows (as an empty
``det.txt``): scored, without a warning.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Callable

import pytest
import yaml

from objecttracker.core.errors import UserError
from objecttracker.evaluation.metrics import clear_metrics
from tests.conftest import REPO_ROOT, shared_path
from tests.test_cli import assert_bad_input, cli_env, model_args, read_yaml, run_cli

SEQ = "TUD-Campus"
SEQ_LENGTH = 71
RUN_FRAMES = 10


def run_module(module: str, *args: str) -> subprocess.CompletedProcess:
    """``python -m objecttracker.MODULE ARGS`` as a user runs it (the CLI's environment)."""
    return subprocess.run([sys.executable, "-m", f"objecttracker.{module}", *args],
                          cwd=REPO_ROOT, env=cli_env(), capture_output=True, text=True,
                          timeout=120)


# -- evaluation: gt.txt and results files ---------------------------------------------------

def reference_dataset(root: Path, *, frames: bool = False) -> tuple[Path, Path, Path]:
    """The motmetrics reference TUD-Campus as a MOT15 dataset (``data/SEQ``, its frames
    linked from ../shared when ``frames``) and a results folder: ``(data, gt, results)``."""
    reference = shared_path("data", "motmetrics-reference", SEQ)
    seq = root / "data" / SEQ
    (seq / "gt").mkdir(parents=True)
    (seq / "seqinfo.ini").write_text(
        f"[Sequence]\nname={SEQ}\nimDir=img1\nframeRate=25\nseqLength={SEQ_LENGTH}\n"
        "imWidth=640\nimHeight=480\nimExt=.jpg\n")
    if frames:
        (seq / "img1").symlink_to(shared_path("data", "mot15", SEQ, "img1"))
    gt, results = seq / "gt" / "gt.txt", root / "results" / f"{SEQ}.txt"
    results.parent.mkdir()
    shutil.copy(reference / "gt.txt", gt)
    shutil.copy(reference / "test.txt", results)
    return root / "data", gt, results


def edit_lines(path: Path, edit: Callable[[int, list[str]], list[str]]) -> None:
    """Rewrite ``path``'s comma-separated lines: ``edit(line_number, fields)``."""
    lines = path.read_text().splitlines()
    path.write_text("".join(",".join(edit(n, line.split(","))) + "\n"
                            for n, line in enumerate(lines, start=1)))


def negative_width_every_third(number: int, fields: list[str]) -> list[str]:
    return fields[:4] + [f"-{fields[4]}"] + fields[5:] if number % 3 == 0 else fields


def on_line(line: int, column: int, value: str) -> Callable[[int, list[str]], list[str]]:
    def edit(number: int, fields: list[str]) -> list[str]:
        return fields[:column] + [value] + fields[column + 1:] if number == line else fields
    return edit


# (case id, file damaged, edit, fragments of the error line after the file's path)
MALFORMED = {
    "gt-negative-width": ("gt", negative_width_every_third, [":3: negative box size"]),
    "gt-fractional-frame": ("gt", on_line(5, 0, "5.5"),
                            [":5: frame number must be an integer >= 1", "'5.5'"]),
    "gt-nan": ("gt", on_line(4, 2, "nan"), [":4: non-finite value"]),
    "gt-inf": ("gt", on_line(6, 5, "inf"), [":6: non-finite value"]),
    "gt-not-numbers": ("gt", on_line(2, 3, "x"), [":2: not a MOT row"]),
    "results-nan": ("results", on_line(3, 1, "nan"), [":3: non-finite value"]),
    "results-negative-height": ("results", on_line(7, 5, "-2"), [":7: negative box size"]),
    "gt-nan-beyond-the-box": ("gt", on_line(3, 7, "nan"), [":3: non-finite value"]),
    "results-fractional-id": ("results", on_line(4, 1, "2.5"), [":4: the id must be an integer"]),
}


def damage(case_id: str, gt: Path, results: Path) -> tuple[Path, list[str]]:
    """Apply case ``case_id`` to the GT or the results; the damaged file, the fragments."""
    which, edit, fragments = MALFORMED[case_id]
    path = gt if which == "gt" else results
    edit_lines(path, edit)
    kind = "ground truth" if which == "gt" else "results"
    return path, [f"{kind} {path}{fragments[0]}", *fragments[1:]]


@pytest.mark.parametrize("case_id", sorted(MALFORMED))
def test_malformed_gt_or_results_is_one_line_naming_the_file_and_line(
        case_id: str, tmp_path: Path) -> None:
    """Each damage would change the scores silently (every third width negated: MOTA
    52.6 -> 20.6 here; frame 5.5 scored as 5); it is refused by the one reader, for the CLI
    (exit 2, one line, no output folder) and the library (``clear_metrics``) alike."""
    data, gt, results = reference_dataset(tmp_path)
    path, fragments = damage(case_id, gt, results)
    out = tmp_path / "out"
    proc = run_module("evaluation.mot", "--data", str(data), "--results",
                      str(results.parent), "--output", str(out), "--no-progress")
    assert_bad_input(proc, out, *fragments)
    with pytest.raises(UserError) as caught:
        clear_metrics(gt, results)
    assert all(fragment in str(caught.value) for fragment in fragments), caught.value


def test_binary_gt_is_one_line(tmp_path: Path) -> None:
    data, gt, results = reference_dataset(tmp_path)
    gt.write_bytes(bytes(range(256)) * 4)
    out = tmp_path / "out"
    proc = run_module("evaluation.mot", "--data", str(data), "--results",
                      str(results.parent), "--output", str(out))
    assert_bad_input(proc, out, f"{gt} is not a text file")


def test_malformed_gt_is_refused_before_the_pipeline_runs(tmp_path: Path) -> None:
    """Running the pipeline (no ``--results``), the GT is read first: a bad one writes
    no ``results/SEQ.txt`` (nor anything else)."""
    data, gt, _ = reference_dataset(tmp_path, frames=True)
    edit_lines(gt, on_line(9, 0, "0"))
    out = tmp_path / "out"
    proc = run_module("evaluation.mot", "--data", str(data), "--output", str(out),
                      "--no-progress", *model_args(), "--set", "Source.MaxFrames=3")
    assert_bad_input(proc, out, f"ground truth {gt}:9: frame number must be an integer >= 1")


@pytest.mark.parametrize("empty", ["gt", "results"])
def test_an_empty_gt_or_results_file_is_no_rows_without_a_warning(
        empty: str, tmp_path: Path) -> None:
    """An empty file is no rows, for the GT and the results alike (as an empty
    ``det.txt``): an empty GT leaves every hypothesis a false positive, empty results
    every GT box a miss; exit 0 and nothing on stderr (no numpy warning)."""
    data, gt, results = reference_dataset(tmp_path)
    boxes = {"gt": len(gt.read_text().splitlines()),
             "results": len(results.read_text().splitlines())}
    (gt if empty == "gt" else results).write_text("")
    out = tmp_path / "out"
    proc = run_module("evaluation.mot", "--data", str(data), "--results",
                      str(results.parent), "--output", str(out))
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    scores = json.loads((out / "metrics.json").read_text())["offline"][SEQ]
    if empty == "gt":
        assert (scores["gt_boxes"], scores["fp"], scores["fn"]) == (0, boxes["results"], 0)
    else:
        assert (scores["gt_boxes"], scores["fp"], scores["fn"]) == (boxes["gt"], 0, boxes["gt"])


# -- replay: damaged run folders ------------------------------------------------------------

@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real run's output folder: the CLI over TUD-Campus's first frames."""
    source = shared_path("data", "mot15", SEQ)
    out = tmp_path_factory.mktemp("replay") / "run"
    proc = run_cli("--no-gui", "--source", str(source), "--output", str(out), *model_args(),
                   "--set", f"Source.MaxFrames={RUN_FRAMES}")
    assert proc.returncode == 0, proc.stderr
    assert read_yaml(out / "summary.yml")["frames_out"] == RUN_FRAMES
    return out


@pytest.fixture
def run_copy(recorded_run: Path, tmp_path: Path) -> Path:
    """A copy of :func:`recorded_run` a test may damage."""
    return Path(shutil.copytree(recorded_run, tmp_path / "run"))


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def replay_refuses(folder: Path, *fragments: str) -> str:
    """Replay ``folder``: exit 2, one line with ``fragments``, the folder unchanged."""
    before = snapshot(folder)
    proc = run_module("pipeline.replay", str(folder))
    # replay writes no output folder: the check of one is vacuous, the rest applies
    line = assert_bad_input(proc, folder.parent / "no-output", *fragments)
    assert proc.stdout == ""
    assert snapshot(folder) == before
    return line


def test_an_intact_run_replays(run_copy: Path) -> None:
    proc = run_module("pipeline.replay", str(run_copy))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.rstrip().endswith(", 0 differ") and proc.stderr == ""


def test_missing_frame_files_are_reported(run_copy: Path) -> None:
    """Two frame files deleted: today's '26 decisions replayed, 0 differ' would vouch
    for decisions it never saw."""
    for frame in (4, 7):
        (run_copy / "frames" / f"{frame:06d}.yml").unlink()
    replay_refuses(run_copy, f"{run_copy}: 2 of the run's {RUN_FRAMES} frame files missing",
                   "first: frames/000004.yml")


def test_a_frame_file_beyond_the_run_is_reported(run_copy: Path) -> None:
    frames = run_copy / "frames"
    shutil.copy(frames / f"{RUN_FRAMES:06d}.yml", frames / f"{RUN_FRAMES + 1:06d}.yml")
    replay_refuses(run_copy, f"1 frame file(s) beyond the run's {RUN_FRAMES} frames",
                   f"first: frames/{RUN_FRAMES + 1:06d}.yml")


DAMAGED = {  # case id: (file, its new content, fragments after the file's path)
    "replay-frame-invalid-yaml": ("frames/000003.yml", b"frame: [3\n", [": line 2: invalid YAML"]),
    "replay-frame-scalar": ("frames/000003.yml", b"42\n", [": expected a mapping, got int"]),
    "replay-frame-alias-bomb": ("frames/000003.yml",
                                b"a: &a [x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a]\n",
                                [": line 2: YAML aliases are not allowed in a run's file"]),
    "replay-frame-binary": ("frames/000003.yml", bytes(range(128, 256)),
                            [": not a UTF-8 text file"]),
    "replay-frame-bad-schedule": ("frames/000003.yml", b"frame: 3\nschedule:\n  decisions: [1]\n",
                                  [": schedule decision 1 is malformed"]),
    "replay-summary-scalar": ("summary.yml", b"just text\n", [": expected a mapping, got str"]),
    "replay-summary-binary": ("summary.yml", bytes(range(128, 256)), [": not a UTF-8 text file"]),
}


@pytest.mark.parametrize("case_id", sorted(DAMAGED))
def test_a_damaged_run_file_is_one_line_naming_it(case_id: str, run_copy: Path) -> None:
    name, content, fragments = DAMAGED[case_id]
    (run_copy / name).write_bytes(content)
    replay_refuses(run_copy, f"{run_copy / name}{fragments[0]}", *fragments[1:])


def test_a_summary_without_config_is_one_line(run_copy: Path) -> None:
    summary = read_yaml(run_copy / "summary.yml")
    del summary["config"]
    (run_copy / "summary.yml").write_text(yaml.safe_dump(summary))
    replay_refuses(run_copy, f"{run_copy / 'summary.yml'}: no 'config' mapping")
