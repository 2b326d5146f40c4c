"""The one YAML reader refuses documents that expand beyond the bounds, before building them."""

from __future__ import annotations

import pytest
import yaml

from rfl_plant_sim.common.bounds import MAX_YAML_ALIASES, MAX_YAML_BYTES, MAX_YAML_DEPTH
from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.files import read_yaml_mapping
from rfl_plant_sim.common.yaml_loader import YamlLimitError, load_bounded


def billion_laughs(levels: int = 10, width: int = 10) -> str:
    lines = [f"lol0: &a0 [{', '.join(['lol'] * width)}]"]
    for i in range(1, levels):
        lines.append(f"lol{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]")
    return "\n".join(lines) + "\n"


def test_billion_laughs_is_refused_at_once(tmp_path) -> None:
    """10**30 nodes once expanded: a loader that expanded before refusing would never return."""
    path = tmp_path / "laughs.yaml"
    path.write_text(billion_laughs(levels=30))
    with pytest.raises(RflError, match=r"laughs.yaml: model file refused: expands to more"):
        read_yaml_mapping(path, "model file")


def test_too_many_aliases_are_refused() -> None:
    text = "base: &b 1\n" + "".join(f"k{i}: *b\n" for i in range(MAX_YAML_ALIASES + 1))
    with pytest.raises(YamlLimitError, match=f"more than {MAX_YAML_ALIASES} aliases"):
        load_bounded(text)
    fine = "base: &b 1\n" + "".join(f"k{i}: *b\n" for i in range(MAX_YAML_ALIASES))
    assert load_bounded(fine)["k0"] == 1


def test_deep_nesting_is_refused() -> None:
    with pytest.raises(YamlLimitError, match="nested deeper"):
        load_bounded("[" * (MAX_YAML_DEPTH + 1) + "]" * (MAX_YAML_DEPTH + 1))
    assert load_bounded("[" * 10 + "]" * 10) == [[[[[[[[[[]]]]]]]]]]


def test_a_recursive_alias_is_refused() -> None:
    with pytest.raises(YamlLimitError, match="contains it"):
        load_bounded("a: &x [1, *x]\n")


def test_merge_keys_and_ordinary_anchors_still_load() -> None:
    data = load_bounded("base: &b {x: 1, y: 2}\nother:\n  <<: *b\n  y: 3\n")
    assert data == {"base": {"x": 1, "y": 2}, "other": {"x": 1, "y": 3}}
    assert load_bounded("a: 1\n") == yaml.safe_load("a: 1\n")


def test_a_yaml_file_over_its_size_limit_is_refused(tmp_path) -> None:
    path = tmp_path / "big.yaml"
    with path.open("wb") as fh:
        fh.truncate(MAX_YAML_BYTES + 1)
    with pytest.raises(RflError, match="larger than the limit"):
        read_yaml_mapping(path, "scenario file")


def test_binary_garbage_is_one_clear_error(tmp_path) -> None:
    path = tmp_path / "garbage.yaml"
    path.write_bytes(b"\xff\xfe\x00\x80" * 10)
    with pytest.raises(RflError, match="garbage.yaml"):
        read_yaml_mapping(path, "model file")
