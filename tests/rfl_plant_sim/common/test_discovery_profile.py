"""The Fast DDS discovery profile every RFL process uses unless the user configured one."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from rfl_plant_sim.common.node_main import use_discovery_profile

NS = {"d": "http://www.eprosima.com"}


@pytest.fixture
def clean_env(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> pytest.MonkeyPatch:
    monkeypatch.delenv("FASTDDS_DEFAULT_PROFILES_FILE", raising=False)
    monkeypatch.delenv("RMW_IMPLEMENTATION", raising=False)
    monkeypatch.chdir(tmp_path)
    return monkeypatch


def test_profile_is_set_and_announces_every_quarter_second(clean_env) -> None:
    import os

    path = use_discovery_profile()
    assert path is not None and os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] == path
    participant = ET.parse(path).getroot().find("d:profiles/d:participant", NS)
    assert participant is not None and participant.get("is_default_profile") == "true"
    period = participant.find("d:rtps/d:builtin/d:discovery_config/d:leaseAnnouncement", NS)
    seconds = int(period.findtext("d:sec", namespaces=NS)) + int(
        period.findtext("d:nanosec", namespaces=NS)) * 1e-9
    assert seconds == 0.25


@pytest.mark.parametrize("setup", ["user_file", "cwd_default", "other_rmw"])
def test_users_configuration_wins(clean_env, tmp_path: Path, setup: str) -> None:
    import os

    if setup == "user_file":
        clean_env.setenv("FASTDDS_DEFAULT_PROFILES_FILE", "/etc/my_profile.xml")
    elif setup == "cwd_default":
        (tmp_path / "DEFAULT_FASTDDS_PROFILES.xml").write_text("<dds/>")
    else:
        clean_env.setenv("RMW_IMPLEMENTATION", "rmw_cyclonedds_cpp")
    assert use_discovery_profile() is None
    expected = "/etc/my_profile.xml" if setup == "user_file" else None
    assert os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE") == expected
