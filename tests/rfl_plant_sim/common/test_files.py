"""Package data folders and YAML mappings (rfl_plant_sim.common.files)."""

from __future__ import annotations

import pytest

from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.files import PackageDataError, package_data_dir, read_yaml_mapping


def test_package_data_dir_finds_the_source_tree() -> None:
    assert (package_data_dir("rfl_plant_sim", "config") / "paper_model.yaml").is_file()


def test_missing_folder_is_a_package_data_error() -> None:
    with pytest.raises(PackageDataError, match="cannot find the 'nope' folder") as info:
        package_data_dir("rfl_plant_sim", "nope")
    assert isinstance(info.value, RflError) and isinstance(info.value, FileNotFoundError)


@pytest.mark.parametrize(
    ("text", "message"),
    [(None, "thing not found"), ("a: [", "not valid YAML"), ("- 1\n", "expected a mapping")],
)
def test_read_yaml_mapping_errors_name_the_file(tmp_path, text, message) -> None:
    path = tmp_path / "f.yaml"
    if text is not None:
        path.write_text(text)
    with pytest.raises(RflError, match=message) as info:
        read_yaml_mapping(path, "thing")
    assert str(path) in str(info.value)


def test_read_yaml_mapping_reads_a_mapping(tmp_path) -> None:
    path = tmp_path / "f.yaml"
    path.write_text("a: 1\n")
    assert read_yaml_mapping(path, "thing", KeyError) == {"a": 1}
