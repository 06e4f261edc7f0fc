"""The appearance cue: colour histograms that tell people apart where boxes overlap."""

from __future__ import annotations

import numpy as np
import pytest

from objecttracker.core.types import Detection
from objecttracker.tracker import appearance
from objecttracker.tracker.multi import match
from tests.conftest import shared_path


def figure(frame: np.ndarray, x: int, top: tuple[int, int, int], legs: tuple[int, int, int],
           width: int = 40, height: int = 80, y: int = 20) -> tuple[float, float, float, float]:
    """Paint a person-sized box: one colour above its middle, another below."""
    frame[y:y + height // 2, x:x + width] = top
    frame[y + height // 2:y + height, x:x + width] = legs
    return float(x), float(y), float(width), float(height)


def test_same_clothes_are_similar_and_other_clothes_are_not() -> None:
    rng = np.random.default_rng(1)
    frame = rng.integers(90, 110, (120, 300, 3), dtype=np.uint8)  # grey, noisy backdrop
    red_blue = figure(frame, 10, (30, 30, 200), (200, 40, 40))
    red_blue_again = figure(frame, 120, (35, 25, 190), (190, 45, 35))
    green_grey = figure(frame, 230, (40, 180, 40), (90, 90, 90))
    looks = appearance.describe(frame, [red_blue, red_blue_again, green_grey])
    assert looks.shape == (3, appearance.DESCRIPTOR_SIZE)
    similar = appearance.similarity(looks, looks)
    assert similar[0, 1] > 0.9
    assert similar[0, 2] < 0.3
    assert np.allclose(np.diag(similar), 1.0, atol=1e-5)


def test_a_box_outside_the_frame_is_similar_to_nothing() -> None:
    frame = np.full((50, 50, 3), 128, np.uint8)
    looks = appearance.describe(frame, [(60.0, 60.0, 10.0, 10.0), (0.0, 0.0, 20.0, 20.0)])
    assert not looks[0].any()
    assert appearance.similarity(looks[:1], looks[1:])[0, 0] == 0.0


@pytest.mark.parametrize("weight, expected", [(0.0, [(0, 1), (1, 0)]), (1.0, [(0, 0), (1, 1)])])
def test_appearance_keeps_identities_where_two_people_cross(weight: float, expected) -> None:
    """Two tracks side by side; on the next frame the people have crossed, so each
    detection overlaps the other's track more.  Overlap alone swaps them; with the
    appearance cue (each detection looks like its own track) they keep their IDs."""
    tracks = [(40.0, 0.0, 40.0, 80.0), (70.0, 0.0, 40.0, 80.0)]
    detections = [(62.0, 0.0, 40.0, 80.0), (48.0, 0.0, 40.0, 80.0)]
    looks_alike = np.array([[0.95, 0.30], [0.30, 0.95]])
    pairs, _, _ = match(tracks, detections, 0.2, similar=looks_alike, weight=weight)
    assert sorted(pairs) == expected


def test_real_pedestrians_look_most_like_themselves() -> None:
    """On real TUD-Campus pedestrians the same GT identity ten frames on is more similar
    than another identity, in most pairs (the cue's point; its cost is in bench)."""
    import cv2

    folder = shared_path("data", "mot15", "TUD-Campus")
    gt = np.loadtxt(folder / "gt" / "gt.txt", delimiter=",")
    first, later = 11, 21
    a, b = gt[gt[:, 0] == first], gt[gt[:, 0] == later]
    common = sorted(set(a[:, 1]) & set(b[:, 1]))
    assert len(common) >= 4
    frame_a = cv2.imread(str(folder / "img1" / f"{first:06d}.jpg"))
    frame_b = cv2.imread(str(folder / "img1" / f"{later:06d}.jpg"))
    box = {gid: tuple(row[2:6]) for row in a for gid in [row[1]]}
    box_b = {gid: tuple(row[2:6]) for row in b for gid in [row[1]]}
    sim = appearance.similarity(appearance.describe(frame_a, [box[g] for g in common]),
                                appearance.describe(frame_b, [box_b[g] for g in common]))
    same = np.diag(sim)
    other = (sim.sum(axis=1) - same) / (len(common) - 1)
    assert (same > other).mean() >= 0.75, sim.round(2)
