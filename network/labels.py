"""Class-name lists for the datasets detectors are trained on, and class filtering.

Label files live in ``network/labels/<dataset>.txt`` (one name per line, in the
network's class-index order), so adding a dataset is dropping in a text file. A dataset
is named, never given as a path: only the names of those files are accepted.
"""

from __future__ import annotations

from pathlib import Path

from objecttracker.core.errors import UserError

LABELS_DIR = Path(__file__).resolve().parent / "labels"


def available_datasets() -> list[str]:
    """Names (lower case) of the datasets with a label file, sorted."""
    return sorted(p.stem for p in LABELS_DIR.glob("*.txt"))


def load_labels(dataset: str) -> list[str]:
    """Return the class names of ``dataset`` (case-insensitive, e.g. ``"COCO"``) by index.

    Raises :class:`UserError` listing the known datasets when there is no label file,
    because the dataset name comes from the user's configuration.
    """
    names = available_datasets()
    name = dataset.strip().lower()
    if name not in names:  # also refuses '../../requirements' and other paths
        shown = dataset if len(dataset) <= 60 else dataset[:55] + "..."
        raise UserError(f"unknown dataset {shown!r}; available: {', '.join(names)}")
    lines = (LABELS_DIR / f"{name}.txt").read_text(encoding="utf-8").splitlines()
    return [line.strip() for line in lines if line.strip()]


def resolve_class_filter(
    labels: list[str], names: list[str], dataset: str = "COCO"
) -> set[int] | None:
    """Turn class names into the set of class indices to keep.

    An empty ``names`` means "every class" and gives ``None`` so detectors can skip
    filtering. Matching is exact on the label text after trimming (case-insensitive).
    An unknown name raises :class:`UserError` listing the valid ones, so a typo in the
    configuration is not silently an empty result.
    """
    if not names:
        return None
    index = {label.lower(): i for i, label in enumerate(labels)}
    keep: set[int] = set()
    for name in names:
        i = index.get(name.strip().lower())
        if i is None:
            raise UserError(
                f"unknown class '{name}' for {dataset}; valid: {', '.join(labels)}"
            )
        keep.add(i)
    return keep
