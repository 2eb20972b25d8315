"""The readers of the JSON contracts name the file, and what is wrong with it.

Each reader (controller, gait, schedule, uncertainty) goes through ``_io.read_json``;
a missing file and a file that is not JSON each give the reader's own error class
with the path in the message. Negative control: a valid file is read, not refused.
"""

from __future__ import annotations

import json

import pytest

from hinfwalk._io import read_json
from hinfwalk.design.types import load_controller
from hinfwalk.errors import InputError, ModelFormatError
from hinfwalk.gait.record import load_gait
from hinfwalk.schedule.law import GainSchedule


@pytest.mark.parametrize("reader, name, error, what", [
    (load_controller, "controller.json", ModelFormatError, "controller file"),
    (load_gait, "gait.json", InputError, "the gait"),
    (GainSchedule.load, "schedule.json", ModelFormatError, "schedule file"),
])
def test_missing_and_broken_files_are_named(tmp_path, reader, name, error, what):
    with pytest.raises(error, match=f"cannot read {what} .*{name}"):
        reader(tmp_path / name)
    (tmp_path / name).write_text('{"format": 1,,}')
    with pytest.raises(error, match=rf"{name} is not valid JSON: .* \(line 1\)"):
        reader(tmp_path / name)


def test_read_json_reads_a_valid_file(tmp_path):
    f = tmp_path / "x.json"
    f.write_text(json.dumps({"a": [1, 2]}))
    assert read_json(f, "file", ValueError) == {"a": [1, 2]}
    with pytest.raises(ValueError, match="cannot read file"):
        read_json(tmp_path / "missing.json", "file", ValueError)
