"""The output writers: frame files in libyaml's text, identical to PyYAML's own."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from objecttracker.logger.folder import SAFE_DUMPER, dump_yaml
from objecttracker.logger.writers import RunWriter
from objecttracker.pipeline.runner import Pipeline
from tests.test_pipeline import make_config


def test_frame_files_are_written_by_libyaml_in_pyyamls_own_text(tmp_path: Path,
                                                                tud_campus: Path,
                                                                yolox_model: Path) -> None:
    if not yaml.__with_libyaml__:
        pytest.skip("this PyYAML has no libyaml (the pure-Python emitter is used)")
    assert SAFE_DUMPER is yaml.CSafeDumper
    writer = RunWriter(tmp_path)
    config = make_config(tud_campus, yolox_model, **{"Source.MaxFrames": 12})
    writer.close(Pipeline(config).run([writer.write_frame]))
    files = sorted((tmp_path / "frames").glob("*.yml"))
    assert len(files) == 12
    for path in files:  # real records: objects, schedules with decisions, floats
        text = path.read_text(encoding="utf-8")
        record = yaml.safe_load(text)
        assert text == yaml.safe_dump(record, sort_keys=False) == dump_yaml(record)
