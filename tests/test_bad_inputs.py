"""The bad-input catalog: every way a user's input can be wrong, and what objecttracker does.

:data:`CATALOG` lists every case with its promised behaviour (``docs/reliability.md``
shows the same table).  A case already exercised elsewhere names the test that covers
it (``covered_by``); every other case runs here, through the command line as a user
would (``tests.test_cli.run_cli``) or, where a fault has to be injected, in-process.

The promise for bad input: exit status 2, exactly one line on stderr that names the
problem, no traceback, and no output file at all (no ``results.txt``, ``summary.yml``,
``results.txt.part`` or ``*.tmp``).  A source that breaks *during* a run (a corrupt image
in a sequence, a truncated video) exits 1 with one line, and the frames before the
break are written completely (``end_reason: source_error: ...`` in ``summary.yml``).
"""

from __future__ import annotations

import errno
import importlib
import math
import os
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import cv2
import numpy as np
import pytest

from objecttracker.network.base import Detector
from objecttracker.core.types import Detection
from tests.conftest import REPO_ROOT, shared_path
from tests.test_cli import (assert_bad_input, frame_files, model_args, read_yaml, run_cli,
                            signal_after_frames, start_cli)

TUD_FRAMES = 71


@dataclass(frozen=True)
class Case:
    id: str
    problem: str  # what is wrong with the input
    promise: str  # what objecttracker does about it
    covered_by: str = ""  # "tests/test_x.py::test_name" when tested elsewhere


BAD = "exit 2, one line"
CATALOG: tuple[Case, ...] = (
    # -- source files -------------------------------------------------------------------
    Case("missing-video", "source path does not exist", f"{BAD}: path does not exist",
         "tests/test_cli.py::test_missing_video"),
    Case("empty-video", "video file of 0 bytes", f"{BAD}: not a readable video"),
    Case("truncated-video", "first 10 KB of a real AVI",
         "the frames that decode are processed, then exit 1, one line: 'ended after k of N "
         "frames (file truncated or corrupt)'; output complete, end_reason source_error"),
    Case("text-as-video", "a text file named .avi", f"{BAD}: not a readable video",
         "tests/test_cli.py::test_not_a_video"),
    Case("random-bytes-video", "64 KB of random bytes named .mp4", f"{BAD}: not a readable video"),
    Case("empty-folder", "an empty folder", f"{BAD}: no images in folder",
         "tests/test_cli.py::test_empty_image_folder"),
    Case("folder-of-non-images", "a folder of .txt/.csv files and a subfolder",
         f"{BAD}: no images in folder"),
    Case("folder-of-undecodable-jpegs", "a folder whose .jpg files are text",
         f"{BAD}: cannot decode image <first file>"),
    Case("corrupt-jpeg-mid-sequence", "frame 10 of a sequence overwritten with garbage",
         "frames 1-9 processed and written, then exit 1, one line: 'cannot decode image "
         ".../000010.jpg'; end_reason source_error"),
    Case("mixed-frame-sizes", "a folder of 320x240, 640x480 and 800x600 frames",
         "handled, exit 0: every frame accounted for, detections in each frame's own "
         "pixels (key-frame boxes inside their frame), all boxes finite"),
    Case("seqinfo-longer", "seqinfo.ini seqLength=20 beside 12 images",
         "exit 0, a warning line naming seqLength; all 12 real frames accounted for"),
    Case("seqinfo-shorter", "seqinfo.ini seqLength=6 beside 12 images",
         "exit 0, a warning line naming seqLength; all 12 real frames accounted for"),
    Case("malformed-seqinfo", "seqinfo.ini with frameRate=fast", f"{BAD}: malformed seqinfo.ini"),
    Case("pattern-without-files", "a printf pattern that matches no file",
         f"{BAD}: no files match pattern",
         "tests/test_cli.py::test_source_pattern_is_not_read_as_yaml"),
    Case("missing-device", "camera device index 57 (no such device)",
         f"{BAD}: cannot open camera device 57"),
    Case("unreachable-stream", "rtsp://127.0.0.1:9/x (nothing listens)",
         f"{BAD}: cannot open stream <url>, within the 5 s stream timeout"),
    Case("non-ascii-digit-names", "image names with non-ASCII digits (frame_²³.jpg, ٠١٢.jpg)",
         "exit 0: they sort as text, every frame accounted for"),
    Case("non-ascii-digit-device", "--source ²³ (superscript digits, not a device index)",
         f"{BAD}: path does not exist"),
    Case("huge-png-header", "a PNG whose header claims 100000x100000 pixels",
         f"{BAD}: cannot decode image ...: OpenCV refused it (pixel limit)"),
    Case("vfr-video", "a variable-frame-rate MKV (OpenCV's frame count overestimates it)",
         "exit 0: not reported truncated, every frame accounted for"),
    Case("truncated-vfr-video", "the first third of that variable-frame-rate MKV",
         "the frames that decode are processed, then exit 1, one line: 'file truncated'"),
    Case("long-name-source", "--source with a 300-byte file name",
         f"{BAD}: 'Source.Path' has a path component of 300 bytes"),
    Case("nul-byte-source-path", "Source.Path with a NUL byte in a config file",
         f"{BAD}: 'Source.Path' contains a NUL byte, names the file"),
    # -- configuration ------------------------------------------------------------------
    Case("yaml-syntax-error", "config file with an unclosed [", f"{BAD}: file, line, YAML syntax error",
         "tests/test_cli.py::test_yaml_syntax_error_in_config_file"),
    Case("missing-config", "config file does not exist", f"{BAD}: config file not found",
         "tests/test_cli.py::test_missing_config_file"),
    Case("binary-config", "config file of binary bytes", f"{BAD}: not a UTF-8 text file",
         "tests/test_cli.py::test_binary_config_file"),
    Case("config-not-a-mapping", "config file holding a YAML list",
         f"{BAD}: expected a mapping of sections"),
    Case("unknown-key-cli", "--set Tracker.Typo=1", f"{BAD}: unknown key, names --set",
         "tests/test_cli.py::test_unknown_key_on_command_line"),
    Case("unknown-key-file", "Tracker.Typo in a config file", f"{BAD}: unknown key, names the file",
         "tests/test_cli.py::test_unknown_key_in_config_file"),
    Case("unknown-section", "a misspelt section (Trackr:)", f"{BAD}: unknown key 'Trackr.Type'"),
    Case("malformed-set", "--set nonsense", f"{BAD}: expected Section.Key=value",
         "tests/test_cli.py::test_malformed_set"),
    Case("wrong-type-cli", "--set Tracker.Interval=abc, Network.Confidence=true",
         f"{BAD}: must be int / int or float", "tests/test_cli.py::test_bad_value"),
    Case("wrong-type-file", "Source.BufferSize: \"big\" in a config file",
         f"{BAD}: 'Source.BufferSize' must be int, names the file"),
    Case("wrong-type-list", "--set Network.Classes=person (not a list)",
         f"{BAD}: 'Network.Classes' must be list"),
    Case("out-of-range-cli", "--set Source.BufferSize=1, Tracker.Scheduler=sometimes",
         f"{BAD}: names the key and the valid range", "tests/test_cli.py::test_bad_value"),
    Case("out-of-range-confidence", "--set Network.Confidence=1.5",
         f"{BAD}: 'Network.Confidence' must be a number in (0, 1]"),
    Case("out-of-range-watchdog", "--set Watchdog.Seconds=-1", f"{BAD}: 'Watchdog.Seconds' must be >= 0"),
    Case("inconsistent-regime", "Tracker.Regime.SlowFps 30 >= FastFps 25",
         f"{BAD}: SlowFps must be below FastFps"),
    Case("max-age-below-interval", "Tracker.Type NONE, Tracker.MaxAge 2 < Tracker.Interval 4",
         f"{BAD}: MaxAge must be at least Interval (motion model alone)"),
    Case("deep-yaml-file", "a config file nested 10000 levels deep ([[[[...]]]])",
         f"{BAD}: names the file: YAML nested deeper than 32 levels"),
    Case("deep-yaml-set", "--set Network.Classes=[[[[...]]]] 10000 levels deep",
         f"{BAD}: names --set Network.Classes: nested deeper than 32 levels"),
    Case("huge-config", "a 2 MiB config file", f"{BAD}: config file is larger than 1 MiB"),
    Case("config-is-fifo", "a named pipe (mkfifo) as the config file",
         f"{BAD}: not a regular file (never opened: it would block)"),
    Case("config-is-device", "/dev/zero (a character device) as the config file",
         f"{BAD}: not a regular file"),
    Case("duplicate-key", "Tracker.Type given twice in one section",
         f"{BAD}: duplicate key 'Type', its line and the first one"),
    Case("repeated-section", "a second Tracker: section further down",
         f"{BAD}: duplicate key 'Tracker', its line and the first one"),
    Case("commented-out-section", "a section whose keys are all commented out (Tracker: null)",
         "exit 0: an empty section, the defaults hold"),
    Case("nul-byte-logger-path", "Logger.Path with a NUL byte in a config file",
         f"{BAD}: 'Logger.Path' contains a NUL byte"),
    Case("long-name-logger-path", "Logger.Path with a 300-byte component in a config file",
         f"{BAD}: 'Logger.Path' has a path component of 300 bytes"),
    Case("nan-number-file", "Tracker.IouThreshold: .nan in a config file",
         f"{BAD}: 'Tracker.IouThreshold' must be a finite number"),
    Case("inf-number-cli", "--set Watchdog.Seconds=.inf", f"{BAD}: 'Watchdog.Seconds' must be a finite number"),
    Case("huge-integer", "--set Source.MaxFrames=10^40", f"{BAD}: names the key and its bound"),
    Case("huge-number", "--set Tracker.Adaptive.BorderThreshold=1.0e+308",
         f"{BAD}: names the key and its bound (<= 255)"),
    Case("too-many-threads", "--set Network.Threads=300", f"{BAD}: 'Network.Threads' ... <= 64"),
    Case("realtime-extreme-fps", "--realtime with Source.Fps=1.0e-300",
         f"{BAD}: 'Source.Fps' must be a number >= 0.001 and <= 1000"),
    # -- model ----------------------------------------------------------------------------
    Case("missing-model", "Network.Model does not exist", f"{BAD}: model not found",
         "tests/test_cli.py::test_missing_model"),
    Case("model-not-onnx", "a Markdown file as Network.Model", f"{BAD}: cannot load model"),
    Case("onnx-wrong-layout-real", "fastestdet_352.onnx with Network.Architecture=yolox",
         f"{BAD}: does not match architecture 'yolox', names the output shape"),
    Case("onnx-wrong-layout-tiny", "a valid ONNX graph whose output is [1, 7]",
         f"{BAD}: matches no known layout, names the output shape [1, 7]"),
    Case("unknown-architecture", "Network.Architecture=resnet",
         f"{BAD}: unknown detector architecture, lists the valid ones"),
    Case("missing-label-file", "Network.Dataset=NOPE (no label file)",
         f"{BAD}: unknown dataset 'NOPE', lists the available ones"),
    Case("unknown-class", "Network.Classes=[unicorn]",
         f"{BAD}: unknown class 'unicorn': the first names, the label file, the closest"),
    Case("long-name-model", "Network.Model with a 300-byte file name",
         f"{BAD}: 'Network.Model' has a path component of 300 bytes"),
    Case("nul-byte-model-path", "Network.Model with a NUL byte in a config file",
         f"{BAD}: 'Network.Model' contains a NUL byte"),
    Case("dataset-as-path", "Network.Dataset=../../requirements (a .txt by relative path)",
         f"{BAD}: unknown dataset, lists the registered ones (a dataset is a name, not a path)"),
    Case("extreme-model-outputs", "an ONNX model whose outputs overflow exp, are inf or NaN",
         "exit 0, only the summary line: no numpy RuntimeWarning; non-finite boxes dropped"),
    # -- tracker --------------------------------------------------------------------------
    Case("unknown-tracker-type", "Tracker.Type=FOO", f"{BAD}: lists the valid types",
         "tests/test_cli.py::test_unknown_tracker_type"),
    Case("unknown-tracker-lib", "Tracker.Lib=foo", f"{BAD}: 'Tracker.Lib' must be one of opencv, dlib"),
    Case("tracker-of-other-lib", "Tracker.Lib=dlib with Tracker.Type=KCF",
         f"{BAD}: 'KCF' for dlib (that is an opencv tracker)"),
    # -- detector output ------------------------------------------------------------------
    Case("zero-area-and-out-of-frame-boxes", "a detector returning empty, negative, outside "
         "and partly outside boxes", "run completes; only finite boxes inside the frame "
         "reach the tracker (empty / outside dropped, partly outside clipped); every output "
         "box finite, non-empty and overlapping the frame"),
    Case("nan-scores", "a detector returning NaN / inf scores and coordinates",
         "run completes; those detections are dropped; output values all finite"),
    # -- output -----------------------------------------------------------------------------
    Case("output-under-a-file", "Logger.Path below a regular file",
         f"{BAD}: cannot write output folder ...: Not a directory"),
    Case("output-is-a-file", "Logger.Path is an existing regular file",
         f"{BAD}: cannot write output folder ...: File exists; the file is untouched"),
    Case("output-in-proc", "Logger.Path in /proc (not writable, even for root)",
         f"{BAD}: cannot write output folder"),
    Case("disk-full-injected", "ENOSPC on the 12th frame file (tests.faults.faulty_sink)",
         f"{BAD}: cannot write output in ...: No space left on device; frames 1-11 whole, "
         "no results.txt(.part), summary.yml says end_reason incomplete, no *.tmp"),
    Case("disk-full-pipeline", "ENOSPC from a sink, Pipeline API",
         "the error propagates after every thread stopped; no partial files",
         "tests/test_faults.py::test_writer_error_stops_the_run_without_partial_files"),
    Case("disk-full-at-close", "ENOSPC while flushing results.txt at the end",
         f"{BAD}: no results.txt, no results.txt.part, summary.yml says incomplete"),
    Case("disk-full-tmpfs", "a real 64 KiB tmpfs as the output folder",
         f"{BAD}: No space left on device; no *.tmp, no results.txt.part, summary.yml "
         "says incomplete"),
    # -- signals ----------------------------------------------------------------------------
    Case("sigint-mid-run", "SIGINT after 3 frames", "exit 130, summary written "
         "(end_reason interrupted), frames_out == frame files",
         "tests/test_cli.py::test_signal_mid_run"),
    Case("sigterm-mid-run", "SIGTERM after 3 frames", "exit 143, summary written "
         "(end_reason terminated), frames_out == frame files",
         "tests/test_cli.py::test_signal_mid_run"),
    Case("sigint-realtime", "SIGINT during a --realtime run", "exit 130, one line, summary "
         "written, frames_out == frame files"),
    Case("sigterm-realtime", "SIGTERM during a --realtime run", "exit 143, one line, summary "
         "written, frames_out == frame files"),
    # -- the output folder: one run at a time, never a mix of runs --------------------------
    Case("two-runs-one-folder", "two runs started at once into one output folder",
         "one is refused at once: exit 2, one line 'in use by another objecttracker run'; "
         "the other completes, its folder holds only its own frames and rows"),
    Case("rerun-shorter", "a 10-frame run into the folder of a 30-frame run",
         "exit 0; exactly frames 1-10, results.txt rows of those frames only, summary of 10"),
    Case("rerun-after-sigkill", "a run killed with SIGKILL mid-run, then a rerun",
         "the killed run's folder says end_reason incomplete (no results.txt); the rerun "
         "clears it and completes"),
    Case("rerun-disk-full", "ENOSPC on the 12th frame file of a rerun over a complete run",
         f"{BAD}; the earlier run's results.txt and frames 12-30 are gone, summary.yml says "
         "end_reason incomplete"),
    Case("rerun-bad-input", "a rerun with a missing model into a complete run's folder",
         f"{BAD}; the earlier run's files are untouched (same bytes)"),
    Case("results-is-a-folder", "results.txt in the output folder is a folder",
         f"{BAD} before the first frame: 'results.txt is a folder'; nothing changed"),
    Case("summary-is-a-folder", "summary.yml in the output folder is a folder",
         f"{BAD} before the first frame: 'summary.yml is a folder'; nothing changed"),
    Case("frames-is-a-file", "frames in the output folder is a regular file",
         f"{BAD} before the first frame: 'frames is not a folder'; nothing changed"),
    # -- models that load but cannot run ------------------------------------------------------
    Case("model-one-channel-input", "an ONNX model with a 1x1x416x416 input",
         f"{BAD}: cannot run on this source's 640x480 frames (the start-up probe)"),
    Case("model-uint8-input", "an ONNX model with a uint8 input",
         f"{BAD}: cannot run on this source's 640x480 frames"),
    Case("model-two-inputs", "an ONNX model with a second input",
         f"{BAD}: cannot run on this source's 640x480 frames"),
    Case("every-detection-fails", "a detector that passes the probe, then fails every frame",
         "exit 1, one line 'every detection failed (n of n)' with the first error; the "
         "frames are written, tracked without detections"),
    # -- signals at start-up and in a row, and the command line -------------------------------
    Case("sigint-during-start-up", "SIGINT while the modules and the model load",
         "exit 130, one line 'objecttracker: interrupted'; nothing written"),
    Case("sigterm-during-start-up", "SIGTERM while the modules and the model load",
         "exit 143, one line 'objecttracker: terminated'; nothing written, never 'bad model'"),
    Case("sigterm-during-stream-open", "SIGTERM while a stream that never answers opens",
         "exit 143, one line 'objecttracker: terminated' once the open gives up (5 s "
         "timeout); nothing written"),
    Case("double-sigint", "two SIGINTs 30 ms apart, BOOSTING tracker",
         "exit 130, one line; a complete folder with end_reason interrupted; no abort"),
    Case("double-sigterm", "two SIGTERMs 30 ms apart, BOOSTING tracker",
         "exit 143, one line; a complete folder with end_reason terminated; no abort"),
    Case("unknown-option", "--bogus on the command line",
         f"{BAD}: 'unrecognized arguments: --bogus (see --help)'"),
    Case("bad-option-value", "--quit-after soon", f"{BAD}: names --quit-after"),
    Case("long-unknown-option", "a 100,000-character unknown option",
         f"{BAD}: the option shown cut, the line within 300 bytes"),
    # -- hostile sources (tests/test_hostile_sources.py) ------------------------------------
    Case("mot-truncated-video",
         "a 30-frame AVI cut to 40 % beside a MOT seqinfo.ini (no img1/, laid out as PETS09-S2L1)",
         "as the same file given directly: the frames that decode are processed, then exit 1, one line 'ended after k of 30 frames (file truncated or corrupt)'; end_reason source_error",
         "tests/test_hostile_sources.py::test_truncated_video_in_a_mot_folder_fails_as_the_video_does"),
    Case("mot-video-seqlength-longer", "seqinfo.ini seqLength=300 beside a 30-frame AVI",
         "exit 0, a warning line naming seqLength; all 30 frames of the video accounted for",
         "tests/test_hostile_sources.py::test_seqlength_longer_than_the_mot_video_is_a_warning"),
    Case("dangling-symlink-mid-folder", "frame 10 of an image folder is a dangling symlink",
         "frames 1-9 written, then exit 1, one line naming 000010.jpg (dangling symlink); later frames never renumbered; end_reason source_error",
         "tests/test_hostile_sources.py::test_hole_in_a_frame_folder_stops_the_run_at_that_frame"),
    Case("fifo-mid-folder", "frame 10 of an image folder is a FIFO",
         "frames 1-9 written, then exit 1, one line '000010.jpg is not a regular file (a FIFO)'; never blocks",
         "tests/test_hostile_sources.py::test_hole_in_a_frame_folder_stops_the_run_at_that_frame"),
    Case("dangling-symlink-mid-pattern", "frame 10 of a %06d.jpg pattern is a dangling symlink",
         "frames 1-9 written, then exit 1, one line naming 000010.jpg",
         "tests/test_hostile_sources.py::test_hole_in_a_frame_folder_stops_the_run_at_that_frame"),
    Case("frames-is-a-symlink", "frames in the output folder is a symlink to another folder",
         f"{BAD} before the first frame: 'frames is a symlink'; the other folder untouched",
         "tests/test_hostile_sources.py::test_symlinked_subfolder_of_the_output_is_refused"),
    Case("snapshots-is-a-symlink",
         "snapshots in the output folder is a symlink to another folder",
         f"{BAD} before the first frame: 'snapshots is a symlink'; the other folder untouched",
         "tests/test_hostile_sources.py::test_symlinked_subfolder_of_the_output_is_refused"),
    Case("pattern-field-too-wide", "--source img/%0300d.jpg (file names of 304 bytes)",
         f"{BAD}: 'a field width of 300 makes file names longer than 255 bytes'",
         "tests/test_hostile_sources.py::test_pattern_whose_names_would_be_too_long_is_refused"),
    Case("pattern-field-huge", "--source img/%0999999999d.jpg",
         f"{BAD} at once: no name is formatted (KBs allocated, not 3.9 GB)",
         "tests/test_hostile_sources.py::test_huge_pattern_field_is_never_formatted"),
    Case("fifo-as-source", "a FIFO named x.avi as the source",
         f"{BAD}: 'not a regular file (a FIFO)'; never opened, never blocks",
         "tests/test_hostile_sources.py::test_source_that_is_no_regular_file_is_one_line"),
    Case("device-as-source", "/dev/zero as the source",
         f"{BAD}: 'not a regular file (a character device)'",
         "tests/test_hostile_sources.py::test_source_that_is_no_regular_file_is_one_line"),
    Case("symlink-loop-source", "a.avi -> b.avi -> a.avi as the source",
         f"{BAD}: 'symlink loop'",
         "tests/test_hostile_sources.py::test_source_that_is_no_regular_file_is_one_line"),
    Case("dangling-symlink-source", "a symlink to a missing file as the source",
         f"{BAD}: 'path does not exist: ...: dangling symlink (to ...)'",
         "tests/test_hostile_sources.py::test_source_that_is_no_regular_file_is_one_line"),
    Case("newline-in-source-path",
         "a newline in the source folder's name (a frame that fails; a seqLength warning)",
         "each message one line, the newline shown as \\n",
         "tests/test_hostile_sources.py::test_newline_in_source_paths_is_one_line"),
    Case("unknown-fourcc-video", "an AVI whose fourcc is QQQQ",
         f"{BAD}: 'not a readable video'; no OpenCV [ERROR:...] lines",
         "tests/test_hostile_sources.py::test_video_opencv_cannot_decode_is_our_line_only"),
    Case("non-utf8-paths", "source and output folders with byte 0xff in their names",
         "exit 0, every frame written; summary.yml valid UTF-8 with the paths as \\xff",
         "tests/test_hostile_sources.py::test_paths_that_are_not_utf8_run_to_the_end"),
    Case("non-utf8-model-path", "Network.Model in a folder whose name holds byte 0xff (onnxruntime, OpenCV)",
         "exit 0, every frame accounted for",
         "tests/test_hostile_sources.py::test_a_model_whose_path_is_not_utf8_loads"),
    Case("non-utf8-recording", "the GUI's Record into an output folder whose name holds byte 0xff",
         "the video is written (cv2.VideoWriter crashed on such a name)",
         "tests/test_gui_recorder.py::test_a_recording_into_a_folder_that_is_not_utf8_is_written"),
    Case("non-utf8-video-name",
         "a video whose name holds byte 0xff (cv2.VideoCapture crashed on it)",
         "exit 0, every frame accounted for",
         "tests/test_hostile_sources.py::test_paths_that_are_not_utf8_run_to_the_end"),
    # -- a stopped process ------------------------------------------------------------------
    Case("sigstop-past-watchdog",
         "kill -STOP for 3 s past a 1 s watchdog, then -CONT (a paused VM)",
         "exit 0: the run goes on to the end of the source; a stopped process is not a stalled stage",
         "tests/test_faults.py::test_a_stopped_and_continued_process_is_not_a_stall"),
    # -- evaluation and replay (tests/test_hostile_eval.py) -----------------------------------
    Case("gt-negative-width", "gt.txt with every third box width negated",
         f"{BAD}: '<gt.txt>:3: negative box size'",
         "tests/test_hostile_eval.py::test_malformed_gt_or_results_is_one_line_naming_the_file_and_line"),
    Case("gt-fractional-frame", "gt.txt frame number 5.5",
         f"{BAD}: '<gt.txt>:5: frame number must be an integer >= 1'",
         "tests/test_hostile_eval.py::test_malformed_gt_or_results_is_one_line_naming_the_file_and_line"),
    Case("gt-nan", "NaN in a gt.txt box",
         f"{BAD}: '<gt.txt>:N: non-finite value'",
         "tests/test_hostile_eval.py::test_malformed_gt_or_results_is_one_line_naming_the_file_and_line"),
    Case("gt-inf", "inf in a gt.txt box",
         f"{BAD}: '<gt.txt>:N: non-finite value'",
         "tests/test_hostile_eval.py::test_malformed_gt_or_results_is_one_line_naming_the_file_and_line"),
    Case("gt-not-numbers", "a gt.txt field that is not a number",
         f"{BAD}: names the file and line",
         "tests/test_hostile_eval.py::test_malformed_gt_or_results_is_one_line_naming_the_file_and_line"),
    Case("results-nan", "NaN track id in a results file",
         f"{BAD}: '<SEQ.txt>:3: non-finite value'",
         "tests/test_hostile_eval.py::test_malformed_gt_or_results_is_one_line_naming_the_file_and_line"),
    Case("results-negative-height", "negative box height in a results file",
         f"{BAD}: names the file and line",
         "tests/test_hostile_eval.py::test_malformed_gt_or_results_is_one_line_naming_the_file_and_line"),
    Case("gt-nan-beyond-the-box", "NaN in a gt.txt column after the box (class, visibility, world)",
         f"{BAD}: '<gt.txt>:3: non-finite value'",
         "tests/test_hostile_eval.py::test_malformed_gt_or_results_is_one_line_naming_the_file_and_line"),
    Case("results-fractional-id", "track id 2.5 in a results file",
         f"{BAD}: '<SEQ.txt>:4: the id must be an integer'",
         "tests/test_hostile_eval.py::test_malformed_gt_or_results_is_one_line_naming_the_file_and_line"),
    Case("gt-binary", "gt.txt of binary bytes",
         f"{BAD}: 'not a text file'",
         "tests/test_hostile_eval.py::test_binary_gt_is_one_line"),
    Case("gt-malformed-before-run", "a bad gt.txt while the evaluation runs the pipeline",
         f"{BAD}, before any run: no results/SEQ.txt",
         "tests/test_hostile_eval.py::test_malformed_gt_is_refused_before_the_pipeline_runs"),
    Case("gt-empty", "gt.txt of 0 bytes",
         "exit 0, no GT rows (every hypothesis a FP), no warning",
         "tests/test_hostile_eval.py::test_an_empty_gt_or_results_file_is_no_rows_without_a_warning"),
    Case("results-empty", "results file of 0 bytes",
         "exit 0, no hypotheses (every GT box a miss), no warning",
         "tests/test_hostile_eval.py::test_an_empty_gt_or_results_file_is_no_rows_without_a_warning"),
    Case("replay-missing-frames", "two frame files deleted from a run",
         f"{BAD}: 'N of the run's M frame files missing (first: frames/...)'",
         "tests/test_hostile_eval.py::test_missing_frame_files_are_reported"),
    Case("replay-extra-frame", "a frame file beyond the run's frames_out",
         f"{BAD}: 'frame file(s) beyond the run's M frames'",
         "tests/test_hostile_eval.py::test_a_frame_file_beyond_the_run_is_reported"),
    Case("replay-frame-invalid-yaml", "a frame file that is invalid YAML",
         f"{BAD}: names the file and line",
         "tests/test_hostile_eval.py::test_a_damaged_run_file_is_one_line_naming_it"),
    Case("replay-frame-alias-bomb", "a frame file holding YAML aliases (an alias bomb)",
         f"{BAD}: 'YAML aliases are not allowed in a run's file', before anything expands",
         "tests/test_hostile_eval.py::test_a_damaged_run_file_is_one_line_naming_it"),
    Case("replay-frame-scalar", "a frame file that is a scalar",
         f"{BAD}: 'expected a mapping'",
         "tests/test_hostile_eval.py::test_a_damaged_run_file_is_one_line_naming_it"),
    Case("replay-frame-binary", "a frame file of binary bytes",
         f"{BAD}: 'not a UTF-8 text file'",
         "tests/test_hostile_eval.py::test_a_damaged_run_file_is_one_line_naming_it"),
    Case("replay-frame-bad-schedule", "a frame file whose schedule decision is not a record",
         f"{BAD}: 'schedule decision 1 is malformed'",
         "tests/test_hostile_eval.py::test_a_damaged_run_file_is_one_line_naming_it"),
    Case("replay-summary-scalar", "summary.yml that is a scalar",
         f"{BAD}: 'expected a mapping'",
         "tests/test_hostile_eval.py::test_a_damaged_run_file_is_one_line_naming_it"),
    Case("replay-summary-binary", "summary.yml of binary bytes",
         f"{BAD}: 'not a UTF-8 text file'",
         "tests/test_hostile_eval.py::test_a_damaged_run_file_is_one_line_naming_it"),
    Case("replay-summary-without-config", "summary.yml without its config",
         f"{BAD}: 'no config mapping'",
         "tests/test_hostile_eval.py::test_a_summary_without_config_is_one_line"),
    # -- batch and hang-up (tests/test_hostile_batch.py) ----------------------------------
    Case("two-batches-one-folder", "a second objecttracker batch into the output folder of a running batch",
         "the second is refused at once: exit 2, one line 'output folder DIR is in use by another objecttracker run'; the first completes, every source once",
         "tests/test_hostile_batch.py::test_second_batch_into_a_folder_in_use_is_refused"),
    Case("batch-driver-sigkill", "SIGKILL of a batch's driver while two workers run",
         "its workers and the resource tracker die with it; the immediate rerun redoes the incomplete sources: exit 0, each source complete once",
         "tests/test_hostile_batch.py::test_workers_die_with_a_killed_driver_and_the_rerun_completes"),
    Case("batch-resume-changed-source", "a batch rerun after an image folder shrank from 19 to 9 frames and a video was rewritten",
         "both run again, not skipped (an unchanged source is still skipped)",
         "tests/test_hostile_batch.py::test_resume_runs_a_changed_source_again"),
    Case("sigterm-ray-batch", "SIGTERM to objecttracker batch --ray local mid-run",
         "exit 143, report lines only (no Ray stack); batch.yml written; no .part, no lock",
         "tests/test_hostile_batch.py::test_stop_signal_to_a_ray_batch"),
    Case("sigint-ray-batch", "SIGINT to objecttracker batch --ray local mid-run",
         "exit 130, report lines only; batch.yml written; no .part, no lock",
         "tests/test_hostile_batch.py::test_stop_signal_to_a_ray_batch"),
    Case("sighup-mid-run", "SIGHUP (kill -HUP) to objecttracker --no-gui after 3 frames",
         "exit 129, summary written (end_reason hangup), frames_out == frame files; no .part, no lock",
         "tests/test_hostile_batch.py::test_hangup_stops_a_run_cleanly"),
    Case("terminal-closed-mid-run", "the controlling terminal (a pty) of a run closed after 3 frames",
         "exit 129, no traceback though stderr writes fail (EIO); summary written (end_reason hangup)",
         "tests/test_hostile_batch.py::test_hangup_stops_a_run_cleanly"),
    Case("sighup-batch", "SIGHUP to a pool batch's whole process group (its shell's terminal closes)",
         "exit 129, report lines only; batch.yml written; running sources end_reason hangup; no .part, no lock",
         "tests/test_hostile_batch.py::test_hangup_stops_a_batch_cleanly"),
    Case("terminal-closed-batch", "the controlling terminal (a pty) of a pool batch closed mid-run",
         "exit 129, no traceback; batch.yml written; no .part, no lock",
         "tests/test_hostile_batch.py::test_hangup_stops_a_batch_cleanly"),
    Case("sigterm-pool-batch", "SIGTERM to a pool batch's driver mid-run",
         "exit 143, report lines only; batch.yml written; no .part, no lock",
         "tests/test_hostile_batch.py::test_hangup_stops_a_batch_cleanly"),
    # -- config, model and library (tests/test_hostile_config.py) --------------------------
    Case("yaml-alias-bomb-file", "a 484-byte YAML alias bomb (billion laughs) as Tracker.Interval or Network.Classes in a config file",
         f"{BAD} at once: 'YAML aliases are not allowed in a config', names the file and line; nothing is expanded",
         "tests/test_hostile_config.py::test_yaml_alias_bomb_is_refused_before_it_expands"),
    Case("yaml-alias-bomb-set", "the same alias bomb in one --set Tracker.Interval= / Network.Classes=",
         f"{BAD} at once: names --set KEY, 'YAML aliases are not allowed in a config'",
         "tests/test_hostile_config.py::test_yaml_alias_bomb_is_refused_before_it_expands"),
    Case("long-value-in-error", "a 100 KB string as Tracker.Interval in a config file",
         f"{BAD}: 'must be int', the value shown cut while it is formatted",
         "tests/test_hostile_config.py::test_a_100_kb_value_is_shown_cut"),
    Case("long-tracker-type", "a 100 KB Tracker.Type in a config file",
         f"{BAD}: 'unknown tracker type', within 300 bytes",
         "tests/test_hostile_config.py::test_a_100_kb_tracker_type_is_one_short_line"),
    Case("model-is-fifo", "a named pipe as Network.Model (Confidence: auto hashes the model)",
         f"{BAD}: 'model ... is not a regular file', never opened (it would block)",
         "tests/test_hostile_config.py::test_model_that_is_not_a_regular_file_is_refused_unopened"),
    Case("model-is-device", "/dev/zero as Network.Model", f"{BAD}: 'model /dev/zero is not a regular file', never read",
         "tests/test_hostile_config.py::test_model_that_is_not_a_regular_file_is_refused_unopened"),
    Case("model-is-folder", "a folder as Network.Model", f"{BAD}: 'model ... is a folder, not a regular file'",
         "tests/test_hostile_config.py::test_model_that_is_not_a_regular_file_is_refused_unopened"),
    Case("deleted-working-folder", "run from a current folder that was removed (mkdir d; cd d; rmdir ../d)",
         f"{BAD}: 'the current folder no longer exists'",
         "tests/test_hostile_config.py::test_run_from_a_removed_folder_is_one_line"),
    Case("unknown-class-closest", "Network.Classes=[persn] / [unicorn] (COCO, 80 names)",
         f"{BAD} within 300 bytes: the first names, the label file's path, the closest names or 'none is close'",
         "tests/test_hostile_config.py::test_unknown_class_names_the_closest_and_where_all_are"),
    Case("dynamic-input-yolox-auto", "yolox_nano.onnx with symbolic input H and W, Architecture auto",
         "exit 0: auto picks yolox at 416, the same rows as Architecture yolox",
         "tests/test_hostile_config.py::test_dynamic_input_yolox_is_found_by_auto"),
    Case("overconfident-model-scores", "a YOLOX model whose objectness is scaled by 1e30",
         "exit 0: every score in results.txt and the frame files is clamped to [0, 1]",
         "tests/test_hostile_config.py::test_scores_beyond_one_are_clamped"),
    Case("tracker-api-bad-settings", "Tracker(kind='BOGUS'), Tracker(max_age=-5, min_hits=0, iou_threshold=7, score_decay=-1), NaN, bool",
         "ValueError (a UserError) naming the field and its range or choices, the range the config states",
         "tests/test_hostile_config.py::test_bad_tracker_settings_raise_value_error"),
    Case("tracker-api-wrong-types", "Tracker.update with a string box, a 3-tuple, a dict, an ndarray, a bad score/class_id/label or frame",
         "TypeError naming the argument and the expected type",
         "tests/test_hostile_config.py::test_wrong_input_types_are_type_errors"),
    Case("tracker-api-non-finite-box", "Tracker.update with NaN / inf boxes and scores",
         "those detections are dropped (as the pipeline's sanitising); no track has a non-finite box",
         "tests/test_hostile_config.py::test_non_finite_boxes_are_dropped_and_array_boxes_taken"),
)
CASES = {case.id: case for case in CATALOG}


def case_ids(*ids: str) -> list:
    for case_id in ids:
        assert case_id in CASES and not CASES[case_id].covered_by, case_id
    return list(ids)


# -- the catalog itself ----------------------------------------------------------------------

def test_catalog_is_complete_and_documented() -> None:
    assert len(CATALOG) >= 25 and len(CASES) == len(CATALOG)
    here = _case_ids_tested_here()
    for case in CATALOG:
        if case.covered_by:
            path, _, name = case.covered_by.partition("::")
            module = importlib.import_module(path.removesuffix(".py").replace("/", "."))
            assert callable(getattr(module, name, None)), case.covered_by
        else:
            assert case.id in here, f"catalog case {case.id} has no test"
    doc = (REPO_ROOT / "docs" / "reliability.md").read_text(encoding="utf-8")
    missing = [case.id for case in CATALOG if f"`{case.id}`" not in doc]
    assert not missing, f"docs/reliability.md does not list {missing}"


def _case_ids_tested_here() -> set[str]:
    """The ``case_id`` values of this module's parametrized tests."""
    found: set[str] = set()
    for name, function in list(globals().items()):
        if not name.startswith("test_"):
            continue
        for mark in getattr(function, "pytestmark", []):
            if mark.name != "parametrize":
                continue
            names = mark.args[0]
            names = [n.strip() for n in names.split(",")] if isinstance(names, str) else names
            if "case_id" not in names:
                continue
            for value in mark.args[1]:
                values = value.values if hasattr(value, "values") else (
                    value if len(names) > 1 else (value,))
                found.add(values[names.index("case_id")])
    return found


# -- helpers ---------------------------------------------------------------------------------

def stderr_lines(proc: subprocess.CompletedProcess) -> list[str]:
    return [line for line in proc.stderr.splitlines() if line.strip()]


def no_partial_files(root: Path) -> None:
    leftovers = [p for p in root.rglob("*")
                 if p.name.endswith((".tmp", ".part")) or p.name.startswith(".")]
    assert not leftovers, leftovers


def tud_frames(tud: Path, count: int) -> list[Path]:
    return sorted((tud / "img1").glob("*.jpg"))[:count]


def write_avi(path: Path, tud: Path, frames: int = 30) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25, (640, 480))
    assert writer.isOpened()
    for frame in tud_frames(tud, frames):
        writer.write(cv2.imread(str(frame)))
    writer.release()


def tiny_onnx(path: Path) -> None:
    """A valid ONNX graph, 1x3x64x64 in, [1, 7] out: not any detector's layout."""
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper

    weight = numpy_helper.from_array(np.ones((3, 7), np.float32), "w")
    axes = numpy_helper.from_array(np.array([2, 3], np.int64), "axes")
    graph = helper.make_graph(
        [helper.make_node("ReduceMean", ["images", "axes"], ["pooled"], keepdims=0),
         helper.make_node("MatMul", ["pooled", "w"], ["output"])],
        "tiny", [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 64, 64])],
        [helper.make_tensor_value_info("output", TensorProto.FLOAT, [1, 7])], [weight, axes])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))


# -- bad input through the command line: exit 2, one line, nothing written ---------------------
# Each builder gets (tmp_path, tud_campus) and returns (extra CLI args, fragments of the line).

Builder = Callable[[Path, Path], tuple[list[str], list[str]]]


def _empty_video(tmp: Path, tud: Path):
    (tmp / "clip.avi").write_bytes(b"")
    return ["--source", str(tmp / "clip.avi")], ["not a readable video", "clip.avi"]


def _random_bytes_video(tmp: Path, tud: Path):
    (tmp / "clip.mp4").write_bytes(np.random.default_rng(1).bytes(64 * 1024))
    return ["--source", str(tmp / "clip.mp4")], ["not a readable video", "clip.mp4"]


def _folder_of_non_images(tmp: Path, tud: Path):
    folder = tmp / "docs"
    (folder / "sub").mkdir(parents=True)
    (folder / "notes.txt").write_text("hello\n")
    (folder / "data.csv").write_text("1,2,3\n")
    return ["--source", str(folder)], ["no images in folder", str(folder)]


def _folder_of_undecodable_jpegs(tmp: Path, tud: Path):
    folder = tmp / "fake"
    folder.mkdir()
    for i in (1, 2, 3):
        (folder / f"{i:06d}.jpg").write_text("not a jpeg\n")
    return ["--source", str(folder)], ["cannot decode image", "000001.jpg"]


def _malformed_seqinfo(tmp: Path, tud: Path):
    seq = tmp / "seq"
    (seq / "img1").mkdir(parents=True)
    shutil.copy(tud_frames(tud, 1)[0], seq / "img1")
    (seq / "seqinfo.ini").write_text("[Sequence]\nname=X\nimDir=img1\nframeRate=fast\n")
    return ["--source", str(seq)], ["malformed", "seqinfo.ini", "frameRate"]


def _missing_device(tmp: Path, tud: Path):
    return ["--source", "57"], ["cannot open camera device 57"]


def _unreachable_stream(tmp: Path, tud: Path):
    return ["--source", "rtsp://127.0.0.1:9/x"], ["cannot open stream rtsp://127.0.0.1:9/x"]


def _config_file(text: str, *fragments: str) -> Builder:
    def build(tmp: Path, tud: Path):
        config = tmp / "mine.yml"
        config.write_text(text)
        return [str(config), "--source", str(tud)], [str(config), *fragments]
    return build


def _settings(*settings: str, fragments: list[str], model: bool = True) -> Builder:
    def build(tmp: Path, tud: Path):
        args = ["--source", str(tud)] + (model_args() if model else [])
        for setting in settings:
            args += ["--set", setting]
        return args, fragments
    return build


def _model_not_onnx(tmp: Path, tud: Path):
    model = tmp / "model.onnx"
    shutil.copy(REPO_ROOT / "README.md", model)
    return (["--source", str(tud), "--set", f"Network.Model={model}"],
            ["cannot load model", str(model)])


def _wrong_layout_real(tmp: Path, tud: Path):
    model = shared_path("models", "fastestdet_352.onnx")
    return (["--source", str(tud), "--set", f"Network.Model={model}",
             "--set", "Network.Architecture=yolox"], [str(model), "yolox", "[1, 85, 22, 22]"])


def _wrong_layout_tiny(tmp: Path, tud: Path):
    model = tmp / "tiny.onnx"
    tiny_onnx(model)
    return (["--source", str(tud), "--set", f"Network.Model={model}"], ["model tiny.onnx", "[1, 7]"])


def _cli_args(*args: str, fragments: list[str]) -> Builder:
    """A builder giving fixed command-line arguments (after the default --source)."""
    def build(tmp: Path, tud: Path):
        return ["--source", str(tud), *args], fragments
    return build


def _huge_png_header(tmp: Path, tud: Path):
    """A valid 4x4 PNG whose IHDR (CRC fixed) claims 100000x100000 pixels."""
    import struct
    import zlib

    ok, encoded = cv2.imencode(".png", np.zeros((4, 4, 3), np.uint8))
    data = bytearray(encoded.tobytes())
    assert ok and data[12:16] == b"IHDR"
    data[16:24] = struct.pack(">II", 100_000, 100_000)
    data[29:33] = struct.pack(">I", zlib.crc32(bytes(data[12:29])))
    (tmp / "huge.png").write_bytes(bytes(data))
    return ["--source", str(tmp / "huge.png")], ["cannot decode image", "huge.png",
                                                 "CV_IO_MAX_IMAGE_PIXELS"]


def _special_config(kind: str) -> Builder:
    """A config 'file' that is a FIFO (made here) or a character device."""
    def build(tmp: Path, tud: Path):
        config = Path("/dev/zero")
        if kind == "fifo":
            config = tmp / "fifo.yml"
            os.mkfifo(config)
        return [str(config), "--source", str(tud)], [str(config), "not a regular file"]
    return build


DEEP = "[" * 10_000 + "]" * 10_000
LONG_NAME = "x" * 296 + ".avi"


BAD_INPUT: dict[str, Builder] = {
    "empty-video": _empty_video,
    "random-bytes-video": _random_bytes_video,
    "folder-of-non-images": _folder_of_non_images,
    "folder-of-undecodable-jpegs": _folder_of_undecodable_jpegs,
    "malformed-seqinfo": _malformed_seqinfo,
    "missing-device": _missing_device,
    "unreachable-stream": _unreachable_stream,
    "config-not-a-mapping": _config_file("- Tracker\n- Source\n", "expected a mapping"),
    "unknown-section": _config_file("Trackr:\n  Type: KCF\n", "Trackr.Type"),
    "wrong-type-file": _config_file('Source:\n  BufferSize: "big"\n', "Source.BufferSize",
                                    "must be int"),
    "wrong-type-list": _settings("Network.Classes=person", model=False,
                                 fragments=["Network.Classes", "must be list"]),
    "out-of-range-confidence": _settings("Network.Confidence=1.5", model=False,
                                         fragments=["Network.Confidence", "(0, 1]"]),
    "out-of-range-watchdog": _settings("Watchdog.Seconds=-1", model=False,
                                       fragments=["Watchdog.Seconds", ">= 0"]),
    "inconsistent-regime": _settings("Tracker.Regime.SlowFps=30",
                                     fragments=["SlowFps", "FastFps"]),
    "max-age-below-interval": _settings("Tracker.Type=NONE", "Tracker.MaxAge=2",
                                        "Tracker.Interval=4",
                                        fragments=["Tracker.MaxAge", "Tracker.Interval", "NONE"]),
    "model-not-onnx": _model_not_onnx,
    "onnx-wrong-layout-real": _wrong_layout_real,
    "onnx-wrong-layout-tiny": _wrong_layout_tiny,
    "unknown-architecture": _settings("Network.Architecture=resnet",
                                      fragments=["unknown detector architecture", "resnet",
                                                 "yolox"]),
    "missing-label-file": _settings("Network.Dataset=NOPE",
                                    fragments=["unknown dataset 'NOPE'", "coco"]),
    "unknown-class": _settings("Network.Classes=[unicorn]",
                               fragments=["unknown class 'unicorn'", "person"]),
    "unknown-tracker-lib": _settings("Tracker.Lib=foo", model=False,
                                     fragments=["Tracker.Lib", "opencv", "dlib"]),
    "tracker-of-other-lib": _settings("Tracker.Lib=dlib", "Tracker.Type=KCF", model=False,
                                      fragments=["KCF", "dlib", "opencv tracker"]),
    "non-ascii-digit-device": _cli_args("--source", "²³",
                                        fragments=["path does not exist", "²³"]),
    "huge-png-header": _huge_png_header,
    "long-name-source": _cli_args("--source", LONG_NAME,
                                  fragments=["'Source.Path'", "300 bytes", "255"]),
    "nul-byte-source-path": _config_file('Source:\n  Path: "clip\\0.avi"\n', "'Source.Path'",
                                         "NUL byte"),
    "deep-yaml-file": _config_file(f"Tracker:\n  Type: {DEEP}\n", "line 2",
                                   "deeper than 32 levels"),
    "deep-yaml-set": _settings(f"Network.Classes={DEEP}", model=False,
                               fragments=["--set Network.Classes", "deeper than 32 levels"]),
    "huge-config": _config_file("# padding\n" * 200_000, "larger than 1 MiB"),
    "config-is-fifo": _special_config("fifo"),
    "config-is-device": _special_config("device"),
    "duplicate-key": _config_file("Tracker:\n  Type: KCF\n  Type: MOSSE\n",
                                  "line 3", "duplicate key 'Type'", "line 2"),
    "repeated-section": _config_file("Tracker:\n  Type: KCF\nSource:\n  BufferSize: 8\n"
                                     "Tracker:\n  Interval: 2\n", "line 5",
                                     "duplicate key 'Tracker'", "line 1"),
    "nul-byte-logger-path": _config_file('Logger:\n  Path: "out\\0put"\n', "'Logger.Path'",
                                         "NUL byte"),
    "long-name-logger-path": _config_file(f"Logger:\n  Path: {LONG_NAME}\n", "'Logger.Path'",
                                          "300 bytes"),
    "nan-number-file": _config_file("Tracker:\n  IouThreshold: .nan\n",
                                    "'Tracker.IouThreshold'", "finite"),
    "inf-number-cli": _settings("Watchdog.Seconds=.inf", model=False,
                                fragments=["--set", "'Watchdog.Seconds'", "finite"]),
    "huge-number": _settings("Tracker.Adaptive.BorderThreshold=1.0e+308", model=False,
                             fragments=["'Tracker.Adaptive.BorderThreshold'", "<= 255"]),
    "huge-integer": _settings(f"Source.MaxFrames={10**40}", model=False,
                              fragments=["'Source.MaxFrames'", "<= 2147483647"]),
    "too-many-threads": _settings("Network.Threads=300", model=False,
                                  fragments=["'Network.Threads'", "<= 64"]),
    "realtime-extreme-fps": _cli_args("--realtime", "--set", "Source.Fps=1.0e-300",
                                      fragments=["'Source.Fps'", ">= 0.001 and <= 1000"]),
    "long-name-model": _settings(f"Network.Model={LONG_NAME}", model=False,
                                 fragments=["'Network.Model'", "300 bytes"]),
    "nul-byte-model-path": _config_file('Network:\n  Model: "m\\0.onnx"\n', "'Network.Model'",
                                        "NUL byte"),
    "dataset-as-path": _settings("Network.Dataset=../../requirements",
                                 fragments=["unknown dataset '../../requirements'", "coco"]),
}


@pytest.mark.parametrize("case_id", case_ids(*BAD_INPUT))
def test_bad_input(case_id: str, tmp_path: Path, tud_campus: Path) -> None:
    args, fragments = BAD_INPUT[case_id](tmp_path, tud_campus)
    out = tmp_path / "out"
    proc = run_cli("--no-gui", *args, "--output", str(out), timeout=60)
    assert_bad_input(proc, out, *fragments)
    no_partial_files(tmp_path)


# -- output folders that cannot be written -------------------------------------------------------

def _output_under_a_file(tmp: Path) -> tuple[Path, str]:
    (tmp / "file.txt").write_text("keep me\n")
    return tmp / "file.txt" / "out", "Not a directory"


def _output_is_a_file(tmp: Path) -> tuple[Path, str]:
    (tmp / "file.txt").write_text("keep me\n")
    return tmp / "file.txt", "File exists"


def _output_in_proc(tmp: Path) -> tuple[Path, str]:
    return Path("/proc/objecttracker-out"), "/proc/objecttracker-out"


OUTPUTS = {"output-under-a-file": _output_under_a_file, "output-is-a-file": _output_is_a_file,
           "output-in-proc": _output_in_proc}


@pytest.mark.parametrize("case_id", case_ids(*OUTPUTS))
def test_unwritable_output(case_id: str, tmp_path: Path, tud_campus: Path) -> None:
    out, fragment = OUTPUTS[case_id](tmp_path)
    proc = run_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                   *model_args(), timeout=60)
    lines = stderr_lines(proc)
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "cannot write output folder" in lines[0] and fragment in lines[0], lines[0]
    if (tmp_path / "file.txt").exists():
        assert (tmp_path / "file.txt").read_text() == "keep me\n"
    assert sorted(p.name for p in tmp_path.iterdir()) in ([], ["file.txt"])


# -- a source that breaks during the run: exit 1, one line, the frames before it complete -------

def assert_source_error(proc: subprocess.CompletedProcess, out: Path, frames: int,
                        *fragments: str) -> dict:
    lines = stderr_lines(proc)
    assert proc.returncode == 1, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    summary = read_yaml(out / "summary.yml")
    assert summary["end_reason"].startswith("source_error: "), summary["end_reason"]
    assert summary["frames_in"] == summary["frames_out"] == frames
    names = sorted(p.name for p in (out / "frames").iterdir())
    assert names == [f"{i:06d}.yml" for i in range(1, frames + 1)]
    for name in names:  # every frame file whole
        assert read_yaml(out / "frames" / name)["frame"] == int(name[:6])
    rows = (out / "results.txt").read_text().splitlines()
    assert all(1 <= int(row.split(",")[0]) <= frames for row in rows)
    no_partial_files(out)
    return summary


@pytest.mark.parametrize("case_id", case_ids("corrupt-jpeg-mid-sequence"))
def test_corrupt_jpeg_mid_sequence(case_id: str, tmp_path: Path, tud_campus: Path) -> None:
    seq = tmp_path / "seq"
    seq.mkdir()
    for frame in tud_frames(tud_campus, 20):
        shutil.copy(frame, seq)
    (seq / "000010.jpg").write_bytes(np.random.default_rng(2).bytes(3000))
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(seq), "--output", str(out), *model_args())
    summary = assert_source_error(proc, out, 9, "cannot decode image", "000010.jpg")
    assert "000010.jpg" in summary["end_reason"]


@pytest.mark.parametrize("case_id", case_ids("truncated-video"))
def test_truncated_video(case_id: str, tmp_path: Path, tud_campus: Path) -> None:
    full = tmp_path / "full.avi"
    write_avi(full, tud_campus, 30)
    clip = tmp_path / "clip.avi"
    clip.write_bytes(full.read_bytes()[:10 * 1024])
    full.unlink()
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(clip), "--output", str(out), *model_args())
    if proc.returncode == 2:  # not even the first frame decoded: plain bad input
        assert_bad_input(proc, out, "not a readable video")
        return
    summary = read_yaml(out / "summary.yml")
    assert_source_error(proc, out, summary["frames_in"], "clip.avi", "of 30 frames",
                        "truncated")
    assert summary["frames_in"] < 30


# -- inputs that are odd but handled ---------------------------------------------------------------

def _frame_sizes(folder: Path) -> dict[int, tuple[int, int]]:
    sizes = {}
    for path in sorted(folder.glob("*.jpg")):
        height, width = cv2.imread(str(path)).shape[:2]
        sizes[int(path.stem)] = (width, height)
    return sizes


def assert_complete_run(proc: subprocess.CompletedProcess, out: Path, frames: int,
                        sizes: dict[int, tuple[int, int]] | None = None) -> list[str]:
    """Exit 0, no traceback, every frame written once; boxes finite and non-empty, and
    on key frames (the detector's boxes) inside their frame."""
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    summary = read_yaml(out / "summary.yml")
    assert summary["end_reason"] == "end_of_stream"
    assert summary["frames_in"] == summary["frames_out"] == frames
    assert sorted(p.name for p in (out / "frames").iterdir()) == \
        [f"{i:06d}.yml" for i in range(1, frames + 1)]
    keys = {i for i in range(1, frames + 1)
            if read_yaml(out / "frames" / f"{i:06d}.yml")["source"] == "network"}
    assert 1 in keys
    for row in (out / "results.txt").read_text().splitlines():
        index, _, x, y, w, h = (float(v) for v in row.split(",")[:6])
        assert all(math.isfinite(v) for v in (x, y, w, h)) and w > 0 and h > 0, row
        if sizes and int(index) in keys:
            width, height = sizes[int(index)]
            assert x >= 0 and y >= 0 and x + w <= width + 0.01 and y + h <= height + 0.01, row
    no_partial_files(out)
    return stderr_lines(proc)


@pytest.mark.parametrize("case_id", case_ids("mixed-frame-sizes"))
def test_mixed_frame_sizes(case_id: str, tmp_path: Path, tud_campus: Path) -> None:
    folder = tmp_path / "mixed"
    folder.mkdir()
    shapes = [(320, 240), (640, 480), (800, 600)]
    for i, frame in enumerate(tud_frames(tud_campus, 12), start=1):
        image = cv2.resize(cv2.imread(str(frame)), shapes[i % 3])
        cv2.imwrite(str(folder / f"{i:06d}.jpg"), image)
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(folder), "--output", str(out), *model_args(),
                   "--set", "Tracker.Interval=2", "--set", "Tracker.Type=KCF")
    assert_complete_run(proc, out, 12, _frame_sizes(folder))
    records = [read_yaml(out / "frames" / f"{i:06d}.yml") for i in range(1, 13)]
    assert any(r["objects"] for r in records)


@pytest.mark.parametrize("case_id, seq_length", [
    pytest.param("seqinfo-longer", 20, id="seqinfo-longer"),
    pytest.param("seqinfo-shorter", 6, id="seqinfo-shorter")])
def test_seqinfo_that_lies_about_length(case_id: str, seq_length: int, tmp_path: Path,
                                        tud_campus: Path) -> None:
    case_ids(case_id)
    seq = tmp_path / "seq"
    (seq / "img1").mkdir(parents=True)
    for frame in tud_frames(tud_campus, 12):
        os.symlink(frame, seq / "img1" / frame.name)
    (seq / "seqinfo.ini").write_text(
        f"[Sequence]\nname=Liar\nimDir=img1\nframeRate=25\nseqLength={seq_length}\n"
        "imWidth=640\nimHeight=480\nimExt=.jpg\n")
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(seq), "--output", str(out), *model_args())
    lines = assert_complete_run(proc, out, 12, {i: (640, 480) for i in range(1, 13)})
    warnings = [line for line in lines if f"seqLength={seq_length}" in line]
    assert len(warnings) == 1 and "12 .jpg files" in warnings[0], lines
    assert len(lines) == 2, lines  # the warning and the run's summary line


# -- detector output that is garbage (in-process: a wrapper around the real detector) ------------

class GarbageDetector(Detector):
    """The real detections, plus boxes and scores no detector should produce."""

    def __init__(self, inner: Detector, kind: str) -> None:
        self.inner, self.kind = inner, kind
        self.calls = 0

    def detect(self, frame: np.ndarray, frame_index: int | None = None) -> list[Detection]:
        self.calls += 1
        height, width = frame.shape[:2]
        real = self.inner.detect(frame, frame_index)

        def det(x, y, w, h, score=0.9):
            return Detection((x, y, w, h), score, 0, "person")
        if self.kind == "boxes":
            garbage = [det(100, 100, 0, 0), det(100, 100, 50, 0), det(10, 10, -50, 50),
                       det(-500, -500, 100, 100), det(width + 10, height + 10, 50, 50),
                       det(width - 20, height - 30, 200, 200), det(-40, 10, 60, 80)]
        else:
            nan, inf = float("nan"), float("inf")
            garbage = [det(10, 10, 50, 50, nan), det(200, 200, 50, 50, inf),
                       det(nan, 10, 50, 50), det(10, 10, inf, 50), det(10, -inf, 50, 50)]
            garbage += [Detection(d.box, nan, d.class_id, d.label) for d in real[:2]]
        return real + garbage

    def close(self) -> None:
        self.inner.close()


@pytest.mark.parametrize("case_id, kind", [
    pytest.param("zero-area-and-out-of-frame-boxes", "boxes",
                 id="zero-area-and-out-of-frame-boxes"),
    pytest.param("nan-scores", "nan", id="nan-scores")])
def test_garbage_detections(case_id: str, kind: str, tmp_path: Path, tud_campus: Path,
                            yolox_model: Path) -> None:
    from objecttracker.logger.writers import RunWriter
    from objecttracker.pipeline.runner import Pipeline, build_detector
    from tests.test_pipeline import assert_every_frame_once, make_config

    case_ids(case_id)
    config = make_config(tud_campus, yolox_model, **{
        "Tracker.Interval": 2, "Source.MaxFrames": 20, "Tracker.Type": "MEDIANFLOW"})
    detector = GarbageDetector(build_detector(config), kind)
    writer = RunWriter(tmp_path)
    results: list = []
    summary = Pipeline(config, detector=detector).run([results.append, writer.write_frame])
    writer.close(summary)
    assert_every_frame_once(results, summary, 20)
    assert detector.calls == 10 and summary["detection_errors"] == 0
    assert any(r.objects for r in results)
    for result in results:
        for obj in result.objects:
            x, y, w, h = obj.box
            assert all(math.isfinite(v) for v in (x, y, w, h, obj.score)), (result.index, obj)
            assert w >= 1 and h >= 1 and 0 < obj.score <= 1, (result.index, obj)
            # overlaps the frame: a predicted (tracked) box may reach past the border,
            # as ground truth does; a detection's box is inside the frame
            assert x < 640 and y < 480 and x + w > 0 and y + h > 0, (result.index, obj)
            if result.source == "network":
                assert x >= 0 and y >= 0 and x + w <= 640 and y + h <= 480, (result.index, obj)
    for row in (tmp_path / "results.txt").read_text().splitlines():
        values = [float(v) for v in row.split(",")[2:7]]
        assert all(math.isfinite(v) for v in values), row
        x, y, w, h = values[:4]
        assert w > 0 and h > 0 and x < 640 and y < 480 and x + w > 0 and y + h > 0, row
    assert "nan" not in (tmp_path / "frames" / "000001.yml").read_text().lower()


# -- disk full ------------------------------------------------------------------------------------

def run_main(*argv: str) -> int:
    import objecttracker

    return objecttracker.main(["--no-gui", *argv])


@pytest.mark.parametrize("case_id", case_ids("disk-full-injected", "rerun-disk-full"))
def test_disk_full_injected(case_id: str, tmp_path: Path, tud_campus: Path, monkeypatch,
                            capfd) -> None:
    from objecttracker.logger.writers import RunWriter
    from tests.faults import Fault, faulty_sink

    out = tmp_path / "out"
    if case_id == "rerun-disk-full":
        clean_run(out, tud_campus, 30)
    full = Fault("raise", calls=[12],
                 error=lambda: OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)))
    write_frame = RunWriter.write_frame
    monkeypatch.setattr(RunWriter, "write_frame", lambda self, result: faulty_sink(
        lambda r: write_frame(self, r), full)(result))
    capfd.readouterr()
    status = run_main("--source", str(tud_campus), "--output", str(out), *model_args(),
                      "--set", "Source.MaxFrames=20")
    err = capfd.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert "cannot write output in" in lines[0] and "No space left on device" in lines[0]
    assert sorted(p.name for p in (out / "frames").iterdir()) == \
        [f"{i:06d}.yml" for i in range(1, 12)]
    assert folder_state(out) == "incomplete"
    no_partial_files(out)


@pytest.mark.parametrize("case_id", case_ids("disk-full-at-close"))
def test_disk_full_at_close(case_id: str, tmp_path: Path, tud_campus: Path, monkeypatch,
                            capfd) -> None:
    from objecttracker.logger.writers import RunWriter

    class FullAtClose:
        """results.txt.part whose final flush fails (the real file is closed first)."""

        def __init__(self, handle) -> None:
            self.handle = handle

        def write(self, text: str) -> int:
            return self.handle.write(text)

        def close(self) -> None:
            self.handle.close()
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    init = RunWriter.__init__

    def patched_init(self, *args, **kwargs) -> None:
        init(self, *args, **kwargs)
        self._results = FullAtClose(self._results)

    monkeypatch.setattr(RunWriter, "__init__", patched_init)
    out = tmp_path / "out"
    status = run_main("--source", str(tud_campus), "--output", str(out), *model_args(),
                      "--set", "Source.MaxFrames=8")
    err = capfd.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert "No space left on device" in lines[0]
    assert len(list((out / "frames").iterdir())) == 8
    assert folder_state(out) == "incomplete"
    no_partial_files(out)


@pytest.fixture
def tiny_tmpfs(tmp_path: Path):
    """A 64 KiB tmpfs (1024 inodes, so the space runs out, not the inodes), or skip."""
    mount = tmp_path / "tiny"
    mount.mkdir()
    if shutil.which("mount") is None:
        pytest.skip("no mount command")
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k,nr_inodes=1024", "tmpfs",
                           str(mount)], capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.strip()}")
    try:
        yield mount
    finally:
        if subprocess.run(["umount", str(mount)], capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(mount)], capture_output=True)


@pytest.mark.parametrize("case_id", case_ids("disk-full-tmpfs"))
def test_disk_full_tmpfs(case_id: str, tiny_tmpfs: Path, tud_campus: Path) -> None:
    out = tiny_tmpfs / "out"
    proc = run_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                   *model_args(), timeout=60)
    lines = stderr_lines(proc)
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "No space left on device" in lines[0] and str(out) in lines[0]
    no_partial_files(tiny_tmpfs)
    assert folder_state(out) == "incomplete"
    frames = sorted((out / "frames").iterdir())
    assert 0 < len(frames) < TUD_FRAMES
    for path in frames:  # whatever is there is whole
        assert read_yaml(path)["frame"] == int(path.name[:6])


# -- odd names, sections and videos that are handled; model outputs that overflow -----------------

def write_vfr_mkv(path: Path, tud: Path, frames: int = 30) -> None:
    """A real variable-frame-rate MKV (MJPEG, PyAV): frame gaps alternate 10, 10, 200 ms."""
    av = pytest.importorskip("av")
    from fractions import Fraction

    with av.open(str(path), "w") as container:
        stream = container.add_stream("mjpeg", rate=25)
        stream.width, stream.height, stream.pix_fmt = 640, 480, "yuvj420p"
        stream.codec_context.time_base = stream.time_base = Fraction(1, 1000)
        pts = 0
        for i, name in enumerate(tud_frames(tud, frames)):
            frame = av.VideoFrame.from_ndarray(cv2.imread(str(name)), format="bgr24")
            frame.pts, frame.time_base = pts, stream.time_base
            pts += 200 if i % 3 == 0 else 10
            container.mux(stream.encode(frame))
        container.mux(stream.encode())


def _non_ascii_names(tmp: Path, tud: Path) -> tuple[list[str], int]:
    folder = tmp / "names"
    folder.mkdir()
    for name, frame in zip(["000001.jpg", "frame_²³.jpg", "٠١٢.jpg", "img٣_7.jpg"],
                           tud_frames(tud, 4)):
        shutil.copy(frame, folder / name)
    return ["--source", str(folder)], 4


def _commented_out_section(tmp: Path, tud: Path) -> tuple[list[str], int]:
    config = tmp / "mine.yml"
    config.write_text("Tracker:\n  # Type: KCF\n  # Interval: 2\nSource:\n  MaxFrames: 6\n")
    return [str(config), "--source", str(tud)], 6


def _vfr_video(tmp: Path, tud: Path) -> tuple[list[str], int]:
    write_vfr_mkv(tmp / "vfr.mkv", tud)
    capture = cv2.VideoCapture(str(tmp / "vfr.mkv"))
    assert capture.get(cv2.CAP_PROP_FRAME_COUNT) > 30  # OpenCV's estimate is wrong
    capture.release()
    return ["--source", str(tmp / "vfr.mkv")], 30


HANDLED = {"non-ascii-digit-names": _non_ascii_names,
           "commented-out-section": _commented_out_section, "vfr-video": _vfr_video}


@pytest.mark.parametrize("case_id", case_ids(*HANDLED))
def test_handled_input(case_id: str, tmp_path: Path, tud_campus: Path) -> None:
    args, frames = HANDLED[case_id](tmp_path, tud_campus)
    out = tmp_path / "out"
    proc = run_cli("--no-gui", *args, "--output", str(out), *model_args())
    lines = assert_complete_run(proc, out, frames)
    assert len(lines) == 1 and "end: end_of_stream" in lines[0], lines


@pytest.mark.parametrize("case_id", case_ids("truncated-vfr-video"))
def test_truncated_vfr_video(case_id: str, tmp_path: Path, tud_campus: Path) -> None:
    full = tmp_path / "full.mkv"
    write_vfr_mkv(full, tud_campus)
    clip = tmp_path / "clip.mkv"
    clip.write_bytes(full.read_bytes()[:full.stat().st_size // 3])
    full.unlink()
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(clip), "--output", str(out), *model_args())
    summary = read_yaml(out / "summary.yml")
    assert 0 < summary["frames_in"] < 30
    assert_source_error(proc, out, summary["frames_in"], "clip.mkv", "truncated")


def extreme_yolox_onnx(path: Path) -> None:
    """A valid ONNX graph with YOLOX's layout at 64x64 ([1, 84, 85], COCO) whose rows are
    one plausible box and values no real model gives: exp overflow, inf, NaN."""
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper

    rows = np.zeros((84, 85), np.float32)
    rows[:, 4] = rows[:, 5] = 0.9  # objectness, person
    rows[0, :4] = (0.5, 0.5, 1.4, 1.4)  # a 32 px box at the first cell
    rows[1, 2:4] = 1e4  # exp overflows
    rows[2, :2] = np.inf  # centre inf: inf - inf in the corners
    rows[3, :] = np.nan
    rows[4, 4] = rows[4, 5] = 3e38  # score overflows
    rows[5, 0] = -np.inf
    rows[6:, 4] = 0.0
    const = numpy_helper.from_array(rows[None], "rows")
    zero = numpy_helper.from_array(np.zeros(1, np.float32), "zero")
    axes = numpy_helper.from_array(np.array([1, 2, 3], np.int64), "axes")
    graph = helper.make_graph(
        [helper.make_node("ReduceMean", ["images", "axes"], ["pooled"], keepdims=0),
         helper.make_node("Mul", ["pooled", "zero"], ["nothing"]),
         helper.make_node("Add", ["nothing", "rows"], ["output"])],
        "extreme", [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 64, 64])],
        [helper.make_tensor_value_info("output", TensorProto.FLOAT, [1, 84, 85])],
        [const, zero, axes])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))


@pytest.mark.parametrize("case_id", case_ids("extreme-model-outputs"))
def test_extreme_model_outputs(case_id: str, tmp_path: Path, tud_campus: Path) -> None:
    """Through the CLI (stderr must hold only the summary line), then in-process with
    every RuntimeWarning an error."""
    import warnings

    from objecttracker.network.registry import DetectorSettings, create_detector

    model = tmp_path / "extreme.onnx"
    extreme_yolox_onnx(model)
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                   "--set", f"Network.Model={model}", "--set", "Network.Architecture=yolox",
                   "--set", "Source.MaxFrames=6")
    lines = assert_complete_run(proc, out, 6)
    assert len(lines) == 1 and "RuntimeWarning" not in proc.stderr, lines
    detector = create_detector(DetectorSettings.of(model, "yolox", confidence=0.3, nms=0.45,
                                                   input_size=None, classes=[], dataset="COCO"))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            found = detector.detect(cv2.imread(str(tud_frames(tud_campus, 1)[0])))
    finally:
        detector.close()
    assert found and all(math.isfinite(v) for d in found for v in (*d.box, d.score))


# -- signals during a live (--realtime) run -----------------------------------------------------------

def stop_signal_cases(template: str) -> list:
    """The SIGINT and SIGTERM variants of a signal case, ``template`` naming its id:
    ``(case_id, signum, exit status, end_reason)``."""
    return [pytest.param(template.format(name), signum, status, reason,
                         id=template.format(name))
            for name, signum, status, reason in (
                ("sigint", signal.SIGINT, 130, "interrupted"),
                ("sigterm", signal.SIGTERM, 143, "terminated"))]


@pytest.mark.parametrize("case_id, signum, status, reason", stop_signal_cases("{}-realtime"))
def test_signal_during_realtime_run(case_id: str, signum: int, status: int, reason: str,
                                    tmp_path: Path, tud_campus: Path) -> None:
    case_ids(case_id)
    out = tmp_path / "out"
    frames_dir = out / "frames"
    returncode, stderr = signal_after_frames(
        ["--realtime", "--source", str(tud_campus), "--set", "Tracker.Type=MOSSE"], out, signum)
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert returncode == status, stderr
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    assert f"end: {reason}" in lines[0], lines[0]
    summary = read_yaml(out / "summary.yml")
    assert summary["end_reason"] == reason and summary["live"] is True
    n_files = len(list(frames_dir.glob("*.yml")))
    assert summary["frames_out"] == n_files < TUD_FRAMES
    assert summary["frames_in"] >= summary["frames_out"]
    no_partial_files(out)



# -- the output folder: one run at a time, never a mix of runs ----------------------------------

def folder_state(out: Path) -> str:
    """Check the output-folder contract and say which state ``out`` is in.

    ``untouched``: no summary (bad input, or a signal during start-up).  ``incomplete``:
    the marker summary and no ``results.txt``.  ``complete``: a summary of this run,
    frame files exactly 1..frames_out, and ``results.txt`` rows of those frames only,
    in order, each whole; nothing partial left.
    """
    if not (out / "summary.yml").exists():
        assert not (out / "results.txt").exists() and not (out / "results.txt.part").exists()
        return "untouched"
    summary = read_yaml(out / "summary.yml")
    if summary["end_reason"] == "incomplete":
        assert not (out / "results.txt").exists()
        return "incomplete"
    frames = summary["frames_out"]
    assert sorted(p.name for p in (out / "frames").iterdir()) == \
        [f"{i:06d}.yml" for i in range(1, frames + 1)], summary
    previous = 0
    for row in (out / "results.txt").read_text().splitlines():
        fields = row.split(",")
        assert len(fields) == 10, row
        index = int(fields[0])
        assert previous <= index <= frames, (row, frames)
        previous = index
    no_partial_files(out)
    return "complete"


def clean_run(out: Path, tud: Path, frames: int) -> subprocess.CompletedProcess:
    """A complete MOSSE run of the first ``frames`` frames of TUD-Campus into ``out``."""
    proc = run_cli("--no-gui", "--source", str(tud), "--output", str(out), *model_args(),
                   "--set", "Tracker.Type=MOSSE", "--set", f"Source.MaxFrames={frames}")
    assert proc.returncode == 0, proc.stderr
    assert folder_state(out) == "complete"
    return proc


#: Two runs at once into one folder, this many times (the goal's count: 20).
CONCURRENT_TRIALS = int(os.environ.get("OBJECTTRACKER_CONCURRENT_TRIALS", 2))


@pytest.mark.parametrize("case_id", case_ids("two-runs-one-folder"))
def test_two_runs_into_one_folder(case_id: str, tmp_path: Path, tud_campus: Path) -> None:
    for trial in range(CONCURRENT_TRIALS):
        out = tmp_path / f"out{trial}"
        args = ("--no-gui", "--source", str(tud_campus), "--output", str(out),
                *model_args(), "--set", "Tracker.Type=MOSSE")
        runs = [start_cli(*args) for _ in range(2)]
        stderrs = [run.communicate(timeout=120)[1] for run in runs]
        codes = [run.returncode for run in runs]
        assert sorted(codes) == [0, 2], stderrs
        refused = stderrs[codes.index(2)]
        lines = [line for line in refused.splitlines() if line.strip()]
        assert len(lines) == 1 and "in use by another objecttracker run" in lines[0], refused
        assert folder_state(out) == "complete"
        assert read_yaml(out / "summary.yml")["frames_out"] == TUD_FRAMES


@pytest.mark.parametrize("case_id", case_ids("rerun-shorter"))
def test_rerun_replaces_the_earlier_run(case_id: str, tmp_path: Path, tud_campus: Path) -> None:
    out = tmp_path / "out"
    clean_run(out, tud_campus, 30)
    clean_run(out, tud_campus, 10)
    assert read_yaml(out / "summary.yml")["frames_out"] == 10  # folder_state: frames 1-10


@pytest.mark.parametrize("case_id", case_ids("rerun-after-sigkill"))
def test_killed_run_is_marked_and_the_rerun_cleans_it(case_id: str, tmp_path: Path,
                                                      tud_campus: Path) -> None:
    out = tmp_path / "out"
    proc = start_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                     *model_args(), "--set", "Tracker.Type=CSRT")
    try:
        deadline = time.monotonic() + 30
        while frame_files(out) < 5 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.02)
        assert proc.poll() is None and frame_files(out) >= 5, proc.communicate()[1]
        proc.kill()
        proc.communicate()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert folder_state(out) == "incomplete"
    assert (out / "results.txt.part").exists() and frame_files(out) >= 5
    clean_run(out, tud_campus, 3)


def _folder_with(kind: str) -> Callable[[Path], str]:
    """Make ``name`` in the output folder the wrong kind of file; return the line's words."""
    def make(out: Path) -> str:
        name, as_folder = {"results-is-a-folder": ("results.txt", True),
                           "summary-is-a-folder": ("summary.yml", True),
                           "frames-is-a-file": ("frames", False)}[kind]
        out.mkdir()
        (out / name).mkdir() if as_folder else (out / name).write_text("mine\n")
        return f"{name} is {'a folder' if as_folder else 'not a folder'}"
    return make


@pytest.mark.parametrize("case_id", case_ids("results-is-a-folder", "summary-is-a-folder",
                                             "frames-is-a-file", "rerun-bad-input"))
def test_folder_that_cannot_take_the_run_is_left_as_it_was(case_id: str, tmp_path: Path,
                                                            tud_campus: Path) -> None:
    out = tmp_path / "out"
    args = ["--no-gui", "--source", str(tud_campus), "--output", str(out), *model_args()]
    if case_id == "rerun-bad-input":
        clean_run(out, tud_campus, 8)
        fragment = "model not found"
        args += ["--set", f"Network.Model={tmp_path / 'missing.onnx'}"]
    else:
        fragment = _folder_with(case_id)(out)
    before = {p.relative_to(out): p.read_bytes() if p.is_file() else None
              for p in out.rglob("*")}
    proc = run_cli(*args, timeout=60)
    lines = stderr_lines(proc)
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert fragment in lines[0] and "Traceback" not in proc.stderr, lines[0]
    assert {p.relative_to(out): p.read_bytes() if p.is_file() else None
            for p in out.rglob("*")} == before


# -- models that load but cannot run: the start-up probe ------------------------------------------

def unrunnable_onnx(path: Path, kind: str) -> None:
    """A valid ONNX graph with YOLOX's output layout ([1, 3549, 85] at 416) that cannot
    take a 1x3x416x416 float frame: a 1-channel input, a uint8 input, or two inputs."""
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper

    channels = 1 if kind == "one-channel" else 3
    dtype = TensorProto.UINT8 if kind == "uint8" else TensorProto.FLOAT
    inputs = [helper.make_tensor_value_info("images", dtype, [1, channels, 416, 416])]
    nodes = [helper.make_node("Cast", ["images"], ["pixels"], to=TensorProto.FLOAT)]
    mean = "mean"
    if kind == "two-inputs":
        inputs.append(helper.make_tensor_value_info("scale", TensorProto.FLOAT, [1, 1, 1, 1]))
        mean = "mean0"
    nodes.append(helper.make_node("ReduceMean", ["pixels", "axes"], [mean], keepdims=1))
    if kind == "two-inputs":
        nodes.append(helper.make_node("Mul", ["mean0", "scale"], ["mean"]))
    nodes += [helper.make_node("Reshape", ["mean", "flat"], ["one"]),
              helper.make_node("Expand", ["one", "shape"], ["output"])]
    constants = [numpy_helper.from_array(np.array([1, 2, 3], np.int64), "axes"),
                 numpy_helper.from_array(np.array([1, 1, 1], np.int64), "flat"),
                 numpy_helper.from_array(np.array([1, 3549, 85], np.int64), "shape")]
    graph = helper.make_graph(nodes, kind, inputs, [helper.make_tensor_value_info(
        "output", TensorProto.FLOAT, [1, 3549, 85])], constants)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))


@pytest.mark.parametrize("case_id", case_ids("model-one-channel-input", "model-uint8-input",
                                             "model-two-inputs"))
def test_model_that_cannot_run_is_refused_before_the_run(case_id: str, tmp_path: Path,
                                                         tud_campus: Path) -> None:
    model = tmp_path / "model.onnx"
    unrunnable_onnx(model, case_id.removeprefix("model-").removesuffix("-input"))
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                   "--set", f"Network.Model={model}", timeout=60)
    assert_bad_input(proc, out, str(model), "cannot run on this source's 640x480 frames")
    no_partial_files(tmp_path)


@pytest.mark.parametrize("case_id", case_ids("every-detection-fails"))
def test_run_whose_every_detection_fails_does_not_succeed(case_id: str, tmp_path: Path,
                                                          tud_campus: Path, monkeypatch,
                                                          capfd) -> None:
    from objecttracker.network.yolox import YoloxDetector

    detect = YoloxDetector.detect

    def fails_on_the_run(self, frame, frame_index=None):
        if frame_index:  # the start-up probe (frame 0) passes
            raise RuntimeError("INVALID_ARGUMENT: unexpected input")
        return detect(self, frame, frame_index)

    monkeypatch.setattr(YoloxDetector, "detect", fails_on_the_run)
    out = tmp_path / "out"
    status = run_main("--source", str(tud_campus), "--output", str(out), *model_args(),
                      "--set", "Source.MaxFrames=12", "--set", "Tracker.Type=MOSSE")
    err = capfd.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 1 and len(lines) == 1 and "Traceback" not in err, err
    assert "every detection failed" in lines[0] and "INVALID_ARGUMENT" in lines[0], lines[0]
    summary = read_yaml(out / "summary.yml")
    assert summary["detection_errors"] == summary["detections_run"] > 0
    assert folder_state(out) == "complete" and summary["frames_out"] == 12


# -- signals at start-up and in a row -------------------------------------------------------------

def wait_for_handlers(proc: subprocess.Popen, timeout: float = 30) -> None:
    """Wait until ``proc`` catches SIGTERM (its ``SigCgt`` mask in /proc): from then on
    a stop signal reaches objecttracker's handlers, not the default action."""
    status = Path(f"/proc/{proc.pid}/status")
    if not status.exists():
        pytest.skip("no /proc/PID/status here")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        caught = [line for line in status.read_text().splitlines()
                  if line.startswith("SigCgt:")]
        if caught and int(caught[0].split()[1], 16) & (1 << (signal.SIGTERM - 1)):
            return
        time.sleep(0.005)
    pytest.fail(f"no SIGTERM handler within {timeout} s: {proc.communicate()[1]}")


@pytest.mark.parametrize("case_id, signum, status, word",
                         stop_signal_cases("{}-during-start-up"))
def test_signal_during_start_up(case_id: str, signum: int, status: int, word: str,
                                tmp_path: Path, tud_campus: Path) -> None:
    case_ids(case_id)
    out = tmp_path / "out"
    proc = start_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                     *model_args())
    wait_for_handlers(proc)
    proc.send_signal(signum)  # the modules, the source and the model are still loading
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == status, stderr
    assert stderr.strip() == f"objecttracker: {word}", stderr
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("case_id", case_ids("sigterm-during-stream-open"))
def test_sigterm_while_a_stream_opens(case_id: str, tmp_path: Path) -> None:
    import socket

    with socket.socket() as server:  # accepts the connection, never answers
        server.bind(("127.0.0.1", 0))
        server.listen(1)
        server.settimeout(30)
        out = tmp_path / "out"
        proc = start_cli("--no-gui", "--source",
                         f"rtsp://127.0.0.1:{server.getsockname()[1]}/x", "--output", str(out))
        try:
            connection, _ = server.accept()
        except TimeoutError:
            proc.kill()
            pytest.fail(f"the stream was never opened: {proc.communicate()[1]}")
        with connection:
            proc.send_signal(signal.SIGTERM)
            _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 143, stderr
    assert stderr.strip() == "objecttracker: terminated", stderr
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("case_id, signum, status, reason", stop_signal_cases("double-{}"))
def test_two_signals_in_a_row_stop_cleanly(case_id: str, signum: int, status: int,
                                           reason: str, tmp_path: Path,
                                           tud_campus: Path) -> None:
    case_ids(case_id)
    out = tmp_path / "out"
    returncode, stderr = signal_after_frames(
        ["--source", str(tud_campus), "--set", "Tracker.Type=BOOSTING"], out, signum,
        repeat=2, gap=0.03)
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert returncode == status, stderr  # not -6 (SIGABRT from C++ terminate)
    assert len(lines) == 1 and f"end: {reason}" in lines[0], stderr
    assert "terminate called" not in stderr
    assert folder_state(out) == "complete"
    assert read_yaml(out / "summary.yml")["end_reason"] == reason


@pytest.mark.parametrize("case_id, args, fragment", [
    pytest.param("unknown-option", ["--bogus"], "unrecognized arguments: --bogus",
                 id="unknown-option"),
    pytest.param("bad-option-value", ["--quit-after", "soon"], "--quit-after",
                 id="bad-option-value"),
    pytest.param("long-unknown-option", ["--" + "x" * 100_000], "unrecognized arguments: --xxx",
                 id="long-unknown-option")])
def test_bad_command_line_is_one_line(case_id: str, args: list[str], fragment: str,
                                      tmp_path: Path) -> None:
    case_ids(case_id)
    proc = run_cli("--no-gui", "--output", str(tmp_path / "out"), *args, timeout=60)
    assert_bad_input(proc, tmp_path / "out", fragment, "(see --help)")


# -- safety: no shell, no unsafe YAML ----------------------------------------------------------

def _product_sources() -> list[Path]:
    skip = {".venv", "tests", ".git", "build", "__pycache__"}
    return [p for p in REPO_ROOT.rglob("*.py")
            if not skip & set(p.relative_to(REPO_ROOT).parts)]


def test_no_shell_and_no_unsafe_yaml_in_the_product() -> None:
    """YAML only through safe_load; no shell anywhere; processes are started only by the
    benchmarks in bench/ (a fresh Python on themselves), never by the product."""
    import re

    unsafe = re.compile(r"shell\s*=\s*True|os\.system\(|os\.popen\(|os\.exec\w*\(|"
                        r"yaml\.(load|unsafe_load|full_load|load_all)\(|Loader\s*=|"
                        r"\beval\(|\bexec\(|pickle")
    spawn = re.compile(r"\bsubprocess\b|\bPopen\(")
    for path in _product_sources():
        text = path.read_text(encoding="utf-8", errors="replace")
        rel = path.relative_to(REPO_ROOT).as_posix()
        assert not unsafe.search(text), f"{rel}: {unsafe.search(text).group(0)}"
        if not rel.startswith("bench/"):
            assert not spawn.search(text), f"{rel} starts processes"
