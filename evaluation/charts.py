"""Charts of evaluation results (matplotlib, PNG, no display needed): per-sequence
score bars and accuracy against speed.  Drawing only: the commands that compute what
is drawn are :mod:`objecttracker.evaluation.plots` and :mod:`objecttracker.evaluation.mot`."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

from objecttracker.core.extras import require

BAR_METRICS = [("MOTA", "mota"), ("IDF1", "idf1"), ("HOTA", "hota")]
TOTAL = "COMBINED"


def _pyplot() -> Any:
    require("matplotlib", "plots").use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt: Any, fig: Any, path: str | Path) -> Path:
    """Lay ``fig`` out, write it to ``path`` (creating its folder), close it."""
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _value(row: Mapping[str, Any], key: str) -> float:
    value = row.get(key)
    return 100.0 * float(value) if value is not None and math.isfinite(float(value)) \
        else float("nan")


def sequence_bars(offline: Mapping[str, Mapping[str, Any]], path: str | Path,
                  realtime: Mapping[str, Mapping[str, Any]] | None = None,
                  title: str = "objecttracker per sequence") -> Path:
    """Grouped bars: per sequence (and COMBINED), MOTA / IDF1 / HOTA in percent."""
    plt = _pyplot()
    names = list(offline)
    runs = [("offline", offline)] + ([("real-time", realtime)] if realtime else [])
    width = 0.8 / (len(BAR_METRICS) * len(runs))
    fig, ax = plt.subplots(figsize=(max(6.0, 1.6 * len(names) + 2), 4.2))
    colours = ["tab:blue", "tab:orange", "tab:green"]
    slot = 0
    for r, (run_name, rows) in enumerate(runs):
        for m, (label, key) in enumerate(BAR_METRICS):
            xs = [i - 0.4 + (slot + 0.5) * width for i in range(len(names))]
            ys = [_value(rows.get(n, {}), key) for n in names]
            bars = ax.bar(xs, ys, width, color=colours[m], alpha=1.0 if r == 0 else 0.55,
                          hatch=None if r == 0 else "//", edgecolor="white",
                          label=label if len(runs) == 1 else f"{label} ({run_name})")
            for bar, y in zip(bars, ys):
                if math.isfinite(y):
                    ax.annotate(f"{y:.0f}", (bar.get_x() + bar.get_width() / 2, max(y, 0)),
                                ha="center", va="bottom", fontsize=7)
            slot += 1
    ax.set_xticks(range(len(names)), names)
    ax.set_ylabel("%")
    low = min([0.0] + [_value(rows.get(n, {}), k) for _, rows in runs for n in names
                       for _, k in BAR_METRICS if math.isfinite(_value(rows.get(n, {}), k))])
    ax.set_ylim(min(0.0, low - 5), 118)  # room for the legend above the bars
    ax.axhline(0, color="black", linewidth=0.6)
    ax.set_title(title)
    ax.legend(fontsize=8, ncol=len(runs), loc="upper right")
    ax.grid(axis="y", alpha=0.3)
    return _save(plt, fig, path)


def accuracy_vs_fps(points: list[Mapping[str, Any]], path: str | Path,
                    title: str = "accuracy vs speed") -> Path:
    """One line per tracker over its intervals: MOTA and HOTA (%) against pipeline FPS.

    ``points``: dicts with ``tracker``, ``interval``, ``fps_pipeline``, ``mota``, ``hota``.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    trackers = list(dict.fromkeys(p["tracker"] for p in points))
    for ax, (label, key) in zip(axes, [("MOTA", "mota"), ("HOTA", "hota")]):
        for tracker in trackers:
            mine = sorted((p for p in points if p["tracker"] == tracker),
                          key=lambda p: p["interval"])
            xs = [float(p["fps_pipeline"]) for p in mine]
            ys = [_value(p, key) for p in mine]
            ax.plot(xs, ys, marker="o", label=tracker)
            for p, x, y in zip(mine, xs, ys):
                ax.annotate(f"{p['interval']}", (x, y), textcoords="offset points",
                            xytext=(4, 4), fontsize=7)
        ax.set_xscale("log")
        ax.set_xlabel("pipeline FPS (log scale)")
        ax.set_ylabel(f"{label} (%)")
        ax.set_title(f"{label} vs FPS (labels: detection interval)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    return _save(plt, fig, path)


def curve_points(ranked: list[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Sweep rows (grid Tracker.Type × Tracker.Interval) as plot points."""
    points = []
    for row in ranked:
        m = row["metrics"]
        points.append({"tracker": row["labels"]["Tracker.Type"],
                       "interval": int(row["labels"]["Tracker.Interval"]),
                       **{k: m.get(k, float("nan")) for k in (
                           "fps_pipeline", "fps_network", "fps_tracker", "mota", "idf1",
                           "hota", "ap")}})
    return sorted(points, key=lambda p: (p["tracker"], p["interval"]))
