"""Every rosdep key a package.xml depends on resolves on every supported distribution.

``tests/data/rosdep_keys.yaml`` records how Jazzy and Kilted resolve each key on their
platform (from ros/rosdistro); the distributions are those with a requirements-ros-<distro>.txt
(docs/distributions.md). A package.xml key missing for one of them fails here, so that
``rosdep install --from-paths src -y --ignore-src`` works on both.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src"
PROJECT = {p.name for p in SRC.iterdir() if (p / "package.xml").is_file()}
DISTROS = sorted(p.name.removeprefix("requirements-ros-").removesuffix(".txt")
                 for p in REPO.glob("requirements-ros-*.txt"))
KEYS = yaml.safe_load((REPO / "tests" / "data" / "rosdep_keys.yaml").read_text())
DEPEND_TAGS = ("depend", "build_depend", "buildtool_depend", "exec_depend", "test_depend",
               "build_export_depend", "doc_depend")


def _depend_keys(package_xml: Path) -> set[str]:
    root = ET.parse(package_xml).getroot()
    return {e.text.strip() for e in root if e.tag in DEPEND_TAGS and e.text} - PROJECT


def _missing(package_xml: Path, resolved: dict[str, str]) -> list[str]:
    return sorted(k for k in _depend_keys(package_xml) if k not in resolved)


def test_both_distributions_are_recorded() -> None:
    assert DISTROS == ["jazzy", "kilted"]
    assert sorted(KEYS["distributions"]) == DISTROS


@pytest.mark.parametrize("distro", DISTROS)
@pytest.mark.parametrize("package", sorted(PROJECT))
def test_every_depend_key_resolves(package: str, distro: str) -> None:
    resolved = KEYS["distributions"][distro]
    missing = _missing(SRC / package / "package.xml", resolved)
    assert not missing, f"{package}/package.xml: no rosdep key on {distro} for {missing}"


@pytest.mark.parametrize("distro", DISTROS)
def test_each_key_resolves_to_a_ros_apt_or_pip_package(distro: str) -> None:
    for key, how in KEYS["distributions"][distro].items():
        kind, _, names = how.partition(" ")
        assert kind in ("ros", "apt", "pip") and names, f"{distro}: {key}: {how!r}"


def test_the_check_sees_a_key_one_distribution_lacks(tmp_path: Path) -> None:
    xml = tmp_path / "package.xml"
    xml.write_text("<package format='3'><name>x</name><exec_depend>rclpy</exec_depend>"
                   "<exec_depend>python3-nonesuch</exec_depend><depend>rfl_plant_sim</depend>"
                   "</package>")
    assert _missing(xml, KEYS["distributions"]["jazzy"]) == ["python3-nonesuch"]
    assert _missing(xml, {"rclpy": "ros package", "python3-nonesuch": "apt x"}) == []
