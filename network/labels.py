"""Class-name lists for the datasets detectors are trained on, and class filtering.

Label files live in ``network/labels/<dataset>.txt`` (one name per line, in the
network's class-index order), so adding a dataset is dropping in a text file. A dataset
is named, never given as a path: only the names of those files are accepted.
"""

from __future__ import annotations

import difflib
from pathlib import Path

from objecttracker.core.errors import UserError, shown

LABELS_DIR = Path(__file__).resolve().parent / "labels"
#: An unknown class's message lists every valid name when they fit in this many bytes
#: (VOC's 20, KITTI's 8); longer lists (COCO's 80 names, 700 bytes) are named by file.
LIST_ALL_BYTES = 160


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
        raise UserError(f"unknown dataset {shown(dataset)}; available: {', '.join(names)}")
    lines = (LABELS_DIR / f"{name}.txt").read_text(encoding="utf-8").splitlines()
    return [line.strip() for line in lines if line.strip()]


def resolve_class_filter(
    labels: list[str], names: list[str], dataset: str = "COCO"
) -> set[int] | None:
    """Turn class names into the set of class indices to keep.

    An empty ``names`` means "every class" and gives ``None`` so detectors can skip
    filtering. Matching is exact on the label text after trimming (case-insensitive).
    An unknown name raises :class:`UserError` (:func:`unknown_class`), so a typo in the
    configuration is not silently an empty result.
    """
    if not names:
        return None
    index = {label.lower(): i for i, label in enumerate(labels)}
    keep: set[int] = set()
    for name in names:
        i = index.get(name.strip().lower())
        if i is None:
            raise unknown_class(name, labels, dataset)
        keep.add(i)
    return keep


def unknown_class(name: str, labels: list[str], dataset: str) -> UserError:
    """The one-line error for a class name ``dataset``'s ``labels`` lack: every valid name
    when they are few; else the first few, where to see all of them (the label file) and
    the closest ones (``difflib``)."""
    listed = ", ".join(labels)
    if len(listed.encode("utf-8")) <= LIST_ALL_BYTES:
        return UserError(f"unknown class {shown(name)} for {dataset}; valid: {listed}")
    by_lower = {label.lower(): label for label in labels}
    close = [by_lower[m] for m in difflib.get_close_matches(str(name).strip().lower(),
                                                             by_lower, n=3)]
    path = LABELS_DIR / f"{dataset.strip().lower()}.txt"
    where = f"all {len(labels)} listed in {path}" if path.is_file() else f"{len(labels)} in all"
    hint = f"closest: {', '.join(close)}" if close else "none is close"
    return UserError(f"unknown class {shown(name)} for {dataset}; valid: "
                     f"{', '.join(labels[:3])}, ... ({where}); {hint}")
