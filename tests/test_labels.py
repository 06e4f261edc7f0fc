"""The five label sets (COCO, VOC, KITTI, OpenImages, Oxford-IIIT Pet) and class filtering."""

from __future__ import annotations

import pytest

from objecttracker.network.labels import (LABELS_DIR, LIST_ALL_BYTES, available_datasets, load_labels,
                                          resolve_class_filter)
from objecttracker.core.errors import UserError

SIZES = {"coco": 80, "voc": 20, "kitti": 8, "openimages": 601, "pet": 37}

# (dataset, index, name): fixed points of each list's class-index order.
ANCHORS = [
    ("coco", 0, "person"), ("coco", 79, "toothbrush"),
    ("voc", 0, "aeroplane"), ("voc", 14, "person"), ("voc", 19, "tvmonitor"),
    ("kitti", 0, "Car"), ("kitti", 3, "Pedestrian"), ("kitti", 7, "Misc"),
    # OpenImages V4 boxable classes in class-descriptions-boxable.csv order (sorted by
    # MID), the order of TensorFlow's oid_v4_label_map.pbtxt (id = index + 1).
    ("openimages", 0, "Tortoise"), ("openimages", 68, "Person"), ("openimages", 399, "Truck"),
    ("openimages", 570, "Car"), ("openimages", 600, "Helmet"),
    # Oxford-IIIT Pet: the dataset's CLASS-ID order (1-based), breeds sorted case-insensitively.
    ("pet", 0, "Abyssinian"), ("pet", 5, "Bengal"), ("pet", 36, "yorkshire_terrier"),
]


@pytest.mark.parametrize("dataset", sorted(SIZES))
def test_label_set_loads_with_expected_size(dataset: str) -> None:
    labels = load_labels(dataset)
    assert len(labels) == SIZES[dataset]
    assert all(label and label == label.strip() for label in labels)


@pytest.mark.parametrize("dataset", sorted(SIZES))
def test_label_set_has_no_duplicates(dataset: str) -> None:
    labels = [label.lower() for label in load_labels(dataset)]
    duplicates = sorted({label for label in labels if labels.count(label) > 1})
    assert not duplicates


@pytest.mark.parametrize("dataset", sorted(SIZES))
def test_label_file_is_clean_text(dataset: str) -> None:
    raw = (LABELS_DIR / f"{dataset}.txt").read_bytes()
    text = raw.decode("utf-8")
    assert text.endswith("\n") and "\r" not in text
    assert all(line == line.strip() and line for line in text.splitlines())


def test_five_datasets_available() -> None:
    assert set(SIZES) <= set(available_datasets())


@pytest.mark.parametrize("spelling,dataset", [
    ("VOC", "voc"), ("KITTI", "kitti"), ("OpenImages", "openimages"), ("PET", "pet"),
    (" coco ", "coco")])
def test_dataset_name_is_case_insensitive(spelling: str, dataset: str) -> None:
    assert load_labels(spelling) == load_labels(dataset)


@pytest.mark.parametrize("dataset,index,name", ANCHORS)
def test_class_index_order(dataset: str, index: int, name: str) -> None:
    assert load_labels(dataset)[index] == name


def test_pet_breeds_in_dataset_order() -> None:
    labels = load_labels("pet")
    assert labels == sorted(labels, key=str.lower)


@pytest.mark.parametrize("dataset,names,expected", [
    ("VOC", ["person", "car"], {14, 6}),
    ("KITTI", ["pedestrian", "Cyclist"], {3, 5}),
    ("OpenImages", ["Person", "man", "Woman"], {68, 307, 227}),
    ("PET", ["Bengal"], {5}),
])
def test_class_filter_by_name(dataset: str, names: list[str], expected: set[int]) -> None:
    assert resolve_class_filter(load_labels(dataset), names, dataset) == expected


@pytest.mark.parametrize("dataset,name", [
    ("VOC", "motorcycle"), ("KITTI", "person"), ("PET", "siamese cat"), ("COCO", "pedestrian")])
def test_unknown_class_lists_valid_ones(dataset: str, name: str) -> None:
    labels = load_labels(dataset)
    with pytest.raises(UserError) as info:
        resolve_class_filter(labels, [labels[0], name], dataset)  # a valid name, then a typo
    message = str(info.value)
    assert "\n" not in message
    assert f"'{name}'" in message and dataset in message
    if len(", ".join(labels).encode()) <= LIST_ALL_BYTES:  # few: every one listed
        assert all(label in message for label in labels)
    else:  # many: the label file that lists them all, and the closest names
        assert str(LABELS_DIR / f"{dataset.lower()}.txt") in message
        assert "closest: " in message or "none is close" in message


def test_unknown_dataset_lists_the_five() -> None:
    with pytest.raises(UserError) as info:
        load_labels("ImageNet")
    message = str(info.value)
    assert "\n" not in message and "ImageNet" in message
    assert all(dataset in message for dataset in SIZES)
