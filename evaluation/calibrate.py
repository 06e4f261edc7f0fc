"""Find the score thresholds that fit a detector, for ``Network.Confidence: auto`` and
``Tracker.HighScore: auto`` (:mod:`objecttracker.network.profiles`).

    python -m objecttracker.evaluation.calibrate MODEL [--architecture auto]
        [--data ../shared/data/mot15] [--seqs PETS09-S2L1 TUD-Campus] [--video-dir asset:]
        [--confidences 0.2 0.3 ...] [--high-scores 0.4 0.5 ...] [--write]

The detector runs once over every sequence at the lowest confidence of the grid; each
(confidence, high score) pair then replays those detections through the every-frame
pipeline (``Network.Architecture: detections-file``: the same tracker, look-ahead and
output as a run on the model) and is scored against the GT with the devkit's rules.

The thresholds are *fitted on one sequence* (``--fit``, default the first of
``--seqs``) and *reported on the others* (held out): the pair with the best mean of
MOTA and IDF1 on the fitting sequence wins (ties: the earlier pair of the grid), and
its held-out score is the worst over the other sequences of that mean.  A pair is
refused when its held-out score is below that of the generic thresholds
(:data:`objecttracker.network.profiles.GENERIC`): then nothing is written and the exit
status is 1.  ``--write`` stores the pair in ``network/profiles.yml`` for this model
file (by sha256) and as its architecture's default, with both figures and the date.
Prints the ranking as Markdown; progress on stderr.
"""

from __future__ import annotations

import argparse
import datetime
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import yaml

from objecttracker.core.errors import UserError
from objecttracker.evaluation.datasets import Sequence as MotSequence
from objecttracker.evaluation.datasets import find_sequences
from objecttracker.evaluation.metrics import clear_metrics
from objecttracker.evaluation.mot import markdown, run_sequence
from objecttracker.network.profiles import GENERIC, PROFILES_FILE, file_sha256
from objecttracker.pipeline.config import Config, load_config

PROG = "objecttracker.evaluation.calibrate"
DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "mot15"
DEFAULT_SEQS = ("PETS09-S2L1", "TUD-Campus")
CONFIDENCES = (0.2, 0.3, 0.4, 0.5)
HIGH_SCORES = (0.4, 0.5, 0.6, 0.65, 0.7, 0.75)


@dataclass(frozen=True)
class Trial:
    """One threshold pair and its scores, per sequence ``(mota, idf1)`` in %."""

    confidence: float
    high_score: float
    scores: dict[str, tuple[float, float]]

    def objective(self, names: Sequence[str]) -> float:
        """The worst over ``names`` of each sequence's mean of MOTA and IDF1."""
        return min((self.scores[n][0] + self.scores[n][1]) / 2.0 for n in names)


@dataclass(frozen=True)
class Fit:
    """The trials ranked on the fitting sequence, and what they give on the others."""

    trials: list[Trial]  # best first on ``fit``
    fit: str
    held_out: list[str]

    @property
    def best(self) -> Trial:
        return self.trials[0]

    @property
    def generic(self) -> Trial | None:
        return next((t for t in self.trials if (t.confidence, t.high_score)
                     == (GENERIC.confidence, GENERIC.high_score)), None)

    def refused(self) -> str | None:
        """Why the best pair must not be written (``None``: it may)."""
        generic = self.generic
        if not self.held_out or generic is None:
            return None
        best, base = self.best.objective(self.held_out), generic.objective(self.held_out)
        if best < base:
            return (f"held out on {', '.join(self.held_out)} the fitted thresholds score "
                    f"{best:.1f}, the generic ones ({GENERIC.confidence:g} / "
                    f"{GENERIC.high_score:g}) {base:.1f}")
        return None


def dump_detections(seq: MotSequence, config: Config, confidence: float, path: Path) -> None:
    """Run the configured detector over ``seq`` at ``confidence``; MOT ``det.txt`` rows."""
    from objecttracker.camera.sources import open_source
    from objecttracker.network.base import sanitize_detections
    from objecttracker.pipeline.runner import build_detector

    detector = build_detector(config.with_overrides({"Network.Confidence": confidence},
                                                    origin=PROG))
    rows = []
    try:
        with open_source(str(seq.require_source())) as source:
            index = 0
            while (frame := source.read()) is not None:
                index += 1
                if seq.length and index > seq.length:
                    break
                height, width = frame.shape[:2]
                for det in sanitize_detections(detector.detect(frame, index), width, height):
                    x, y, w, h = det.box
                    rows.append(f"{index},-1,{x:.2f},{y:.2f},{w:.2f},{h:.2f},{det.score:.5f}\n")
    finally:
        detector.close()
    path.write_text("".join(rows), encoding="utf-8")


def replaying(config: Config, detections: Path, confidence: float, high_score: float,
              origin: str = PROG) -> Config:
    """``config`` with its detector replaced by a dump of :func:`dump_detections`.

    ``confidence`` filters the dump and no NMS runs again: the dump is already
    suppressed, and suppression only ever removes a box under a higher-scoring one, so
    filtering after it keeps exactly the boxes the model gives at that threshold.
    """
    return config.with_overrides({
        "Network.Architecture": "detections-file", "Network.Model": str(detections),
        "Network.Confidence": confidence, "Network.Nms": 1.0,
        "Tracker.HighScore": high_score, "Logger.Status": False}, origin=origin)


def replay(seq: MotSequence, config: Config, detections: Path, confidence: float,
           high_score: float) -> tuple[float, float]:
    """MOTA and IDF1 (%) of the every-frame pipeline on ``detections`` at these thresholds."""
    run_config = replaying(config.with_overrides({"Tracker.Scheduler": "every_frame"},
                                                 origin=PROG),
                           detections, confidence, high_score)
    with tempfile.TemporaryDirectory(prefix="objecttracker-calibrate-") as folder:
        results = Path(folder) / "results.txt"
        run_sequence(seq, run_config, progress=False, results_path=results)
        metrics = clear_metrics(seq.require_gt(), results)  # CLEAR and IDF1 only: fast
    return 100.0 * metrics["mota"], 100.0 * metrics["idf1"]


def calibrate(config: Config, sequences: list[MotSequence], confidences: Sequence[float],
              high_scores: Sequence[float], fit: str | None = None) -> Fit:
    """Every pair of the grid (high score >= confidence, the generic pair always in it),
    ranked on the sequence ``fit`` (default: the first), held out on the others."""
    fit = fit or sequences[0].name
    if fit not in {s.name for s in sequences}:
        raise UserError(f"--fit {fit}: not one of the sequences ({', '.join(s.name for s in sequences)})")
    trials: list[Trial] = []
    with tempfile.TemporaryDirectory(prefix="objecttracker-calibrate-") as folder:
        dumps = {}
        for seq in sequences:
            print(f"{PROG}: detecting on {seq.name}", file=sys.stderr, flush=True)
            dumps[seq.name] = Path(folder) / f"{seq.name}.txt"
            dump_detections(seq, config, min(confidences), dumps[seq.name])
        pairs = [(c, h) for c in confidences for h in high_scores if h >= c]
        generic = (GENERIC.confidence, GENERIC.high_score)
        if generic not in pairs and GENERIC.confidence >= min(confidences):  # in the dump
            pairs.append(generic)
        for number, (conf, high) in enumerate(pairs, start=1):
            print(f"{PROG}: {number}/{len(pairs)} confidence {conf} high score {high}",
                  file=sys.stderr, flush=True)
            trials.append(Trial(conf, high, {
                seq.name: replay(seq, config, dumps[seq.name], conf, high)
                for seq in sequences}))
    return Fit(sorted(trials, key=lambda t: -t.objective([fit])), fit,
               [s.name for s in sequences if s.name != fit])


def write_profile(model: Path, architecture: str, fitted: Fit, command: str) -> None:
    """Store the best pair of ``fitted`` for this model file and as ``architecture``'s
    default, with its scores on the fitting and on the held-out sequences."""
    best = fitted.best
    text = PROFILES_FILE.read_text(encoding="utf-8")
    table: dict[str, Any] = yaml.safe_load(text) or {}
    header = text.split("\n\n", 1)[0]
    digest = file_sha256(model)
    entry = {"name": model.name, "sha256": digest, "architecture": architecture,
             "confidence": best.confidence, "high_score": best.high_score,
             "calibrated": {"date": datetime.date.today().isoformat(), "command": command,
                            "every_frame": {
                                "fit": _figures(best, [fitted.fit]),
                                "held_out": _figures(best, fitted.held_out),
                                "generic_held_out": _figures(fitted.generic, fitted.held_out)
                                if fitted.generic else {}}}}
    models = [e for e in table.get("models", []) if e.get("sha256") != digest] + [entry]
    architectures = dict(table.get("architectures", {}))
    architectures[architecture] = {"confidence": best.confidence,
                                   "high_score": best.high_score, "from": model.name}
    body = yaml.safe_dump({"models": sorted(models, key=lambda e: e["name"]),
                           "architectures": dict(sorted(architectures.items()))},
                          sort_keys=False, width=100)
    PROFILES_FILE.write_text(f"{header}\n\n{body}", encoding="utf-8")


def _figures(trial: Trial, names: Sequence[str]) -> dict[str, dict[str, float]]:
    return {n: {"mota": round(trial.scores[n][0], 1), "idf1": round(trial.scores[n][1], 1)}
            for n in names}


def ranking(fitted: Fit, top: int = 10) -> str:
    names = [fitted.fit] + fitted.held_out
    header = ["Confidence", "HighScore", f"fit ({fitted.fit})", "held out (worst)"] + [
        f"{n} MOTA / IDF1" for n in names]
    shown = fitted.trials[:top]
    if fitted.generic is not None and fitted.generic not in shown:
        shown.append(fitted.generic)
    rows = [[f"{t.confidence:g}", f"{t.high_score:g}", f"{t.objective([fitted.fit]):.1f}",
             f"{t.objective(fitted.held_out):.1f}" if fitted.held_out else "—"]
            + [f"{t.scores[n][0]:.1f} / {t.scores[n][1]:.1f}" for n in names]
            for t in shown]
    return markdown(header, rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("model", type=Path, help="ONNX detector to calibrate")
    parser.add_argument("--architecture", default="auto")
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA,
                        help="MOTChallenge dataset folder (default: ../shared/data/mot15)")
    parser.add_argument("--seqs", nargs="+", default=list(DEFAULT_SEQS))
    parser.add_argument("--fit", default=None,
                        help="the sequence the thresholds are fitted on (default: the first "
                             "of --seqs); the others are held out")
    parser.add_argument("--video-dir", default="asset:",
                        help="where sequences without img1/ find their video (default: "
                             "the asset cache)")
    parser.add_argument("--confidences", type=float, nargs="+", default=list(CONFIDENCES))
    parser.add_argument("--high-scores", type=float, nargs="+", default=list(HIGH_SCORES))
    parser.add_argument("--write", action="store_true",
                        help=f"store the best pair in {PROFILES_FILE.name}")
    args = parser.parse_args(argv)
    try:
        if not args.model.is_file():
            raise UserError(f"model not found: {args.model}")
        config = load_config(None).with_overrides({
            "Network.Model": str(args.model), "Network.Architecture": args.architecture},
            origin=PROG)
        sequences = find_sequences(args.data, args.seqs, video_dir=args.video_dir)
        fitted = calibrate(config, sequences, args.confidences, args.high_scores, args.fit)
    except UserError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    print(ranking(fitted))
    best = fitted.best
    held = (f", held out {best.objective(fitted.held_out):.1f}" if fitted.held_out else "")
    print(f"\nbest on {fitted.fit}: Network.Confidence {best.confidence:g}, Tracker.HighScore "
          f"{best.high_score:g} (mean of MOTA and IDF1 {best.objective([fitted.fit]):.1f}"
          f"{held})")
    refusal = fitted.refused()
    if refusal:
        print(f"{PROG}: refused: {refusal}; nothing written", file=sys.stderr)
        return 1
    if args.write:
        architecture = args.architecture if args.architecture != "auto" else _architecture(config)
        command = "python -m " + " ".join([PROG] + [str(a) for a in (argv or sys.argv[1:])])
        write_profile(args.model, architecture, fitted, command)
        print(f"written to {PROFILES_FILE}")
    return 0


def _architecture(config: Config) -> str:
    """The architecture ``auto`` picks for the configured model."""
    from objecttracker.network.registry import architecture_name
    from objecttracker.pipeline.runner import build_detector

    detector = build_detector(config)
    try:
        return architecture_name(detector) or "auto"
    finally:
        detector.close()


if __name__ == "__main__":
    sys.exit(main())
