"""Bags across ROS 2 distributions: a lock-step run on this venv's distribution and the same run
on the other supported one (its venv beside this one: ``make setup ROS_DISTRO=...``) give the
same samples and metrics, and each side reads, verifies and analyses the other's bag.

The distributions are those with a ``requirements-ros-<distro>.txt``; Kilted lives in
``.venv``, any other in ``.venv-<distro>`` (docs/distributions.md). Without the other venv the
tests skip, except under CI (``CI`` set), which sets up both and where they fail instead.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from node_processes import finish_rfl
from numpy.testing import assert_allclose

from rfl_msgs_tools.bag import bag_info, read_run
from rfl_msgs_tools.bag.format import RFL_TOPIC_TYPES, typestore
from rfl_msgs_tools.bag.provenance import ros_distro
from rfl_plant_sim.common.records import SIGNAL_FIELDS
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_reference.tracking.metrics import compute_metrics

pytestmark = pytest.mark.graph
REPO = Path(__file__).resolve().parents[2]
#: The distribution whose venv is ``.venv`` (the Makefile's default).
DEFAULT_DISTRO = "kilted"
#: Every distribution the project pins wheels for.
DISTROS = sorted(p.name.removeprefix("requirements-ros-").removesuffix(".txt")
                 for p in REPO.glob("requirements-ros-*.txt"))
#: The run: R200 on the first two steps of variable_periodic_step (10 deg at 1 s, -10 deg at
#: 6 s), 5500 samples.
RUN = ("--controller", "R200", "--scenario", "variable_periodic_step", "--mode", "lockstep",
       "--duration", "11")
SAMPLES = 5500
#: Upper bound for the two runs side by side on a loaded 2-core machine, s.
RUN_TIMEOUT_S = 240.0
#: Upper bound for one offline command (bag info, metrics) of the other venv, s.
CLI_TIMEOUT_S = 120.0
#: Equal numbers on both distributions: absolute tolerance.
ATOL = 1e-9
DT_S = load_model_file(paper_model_path()).dt


def venv_of(distro: str) -> Path:
    """The venv ``make setup ROS_DISTRO=distro`` builds in this checkout."""
    return REPO / (".venv" if distro == DEFAULT_DISTRO else f".venv-{distro}")


#: This interpreter's distribution, from its rclpy release (not from ROS_DISTRO).
HERE = ros_distro({})


def _other() -> tuple[str, Path]:
    others = [d for d in DISTROS if d != HERE]
    for distro in others:
        python = venv_of(distro) / "bin" / "python"
        if python.is_file():
            return distro, python
    reason = (f"no venv of {' or '.join(others)} beside this {HERE} one "
              f"({', '.join(str(venv_of(d).relative_to(REPO)) for d in others)}): "
              f"make setup ROS_DISTRO={others[0] if others else '?'}")
    if os.environ.get("CI"):
        pytest.fail(f"CI sets up every distribution's venv, but {reason}")
    pytest.skip(reason)


def clean_environment(environ: dict[str, str] | None = None) -> dict[str, str]:
    """The environment for another venv's Python: without this venv's ROS 2 libraries.

    The ROS 2 wheels' ``ros_wheels_bootstrapper`` re-executes Python with its venv's library
    folders on ``LD_LIBRARY_PATH`` and sets ``_ROS_WHEELS_BOOTSTRAP_COMPLETE``; a child that
    inherits both skips its own bootstrap and loads this venv's libraries (Kilted's
    libfastrtps instead of Jazzy's). Each run also claims its own ROS domain.
    """
    env = dict(os.environ if environ is None else environ)
    for name in ("_ROS_WHEELS_BOOTSTRAP_COMPLETE", "ROS_DISTRO", "ROS_DOMAIN_ID",
                 "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        env.pop(name, None)
    prefix = Path(sys.prefix).resolve()
    kept = [p for p in env.pop("LD_LIBRARY_PATH", "").split(os.pathsep)
            if p and not Path(p).resolve().is_relative_to(prefix)]
    if kept:
        env["LD_LIBRARY_PATH"] = os.pathsep.join(kept)
    return env


def _rfl(python: Path, *args: str | Path) -> subprocess.Popen:
    env = clean_environment()
    return subprocess.Popen([str(python), "-m", "rfl_msgs_tools.cli", *map(str, args)],
                            env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def _run_rfl(python: Path, *args: str | Path, timeout_s: float = CLI_TIMEOUT_S) -> None:
    result = finish_rfl(_rfl(python, *args), timeout_s)
    assert result.returncode == 0, f"{python} rfl {args}:\n{result.stderr[-3000:]}"


@dataclass
class Runs:
    """The two bags and what the other distribution's ``rfl`` said about each."""

    other: str
    bags: dict[str, Path]
    #: distro that wrote the bag -> ``rfl bag info --json`` of the other venv
    other_info: dict[str, dict[str, Any]]
    #: distro that wrote the bag -> ``rfl metrics --json`` of the other venv
    other_metrics: dict[str, dict[str, Any]]


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Runs:
    other, other_python = _other()
    root = tmp_path_factory.mktemp("cross")
    bags = {HERE: root / HERE, other: root / other}
    # each run claims a free domain of its own (neither sees the other's nodes)
    procs = {d: _rfl(p, "hil", *RUN, "--out", bags[d])
             for d, p in ((HERE, Path(sys.executable)), (other, other_python))}
    for distro, proc in procs.items():
        result = finish_rfl(proc, RUN_TIMEOUT_S)
        assert result.returncode == 0, f"{distro}: {result.stderr[-3000:]}"
    info, metrics = {}, {}
    for distro, bag in bags.items():
        _run_rfl(other_python, "bag", "info", bag, "--json", root / f"{distro}.info.json")
        _run_rfl(other_python, "metrics", bag, "--json", root / f"{distro}.metrics.json")
        info[distro] = json.loads((root / f"{distro}.info.json").read_text())
        metrics[distro] = json.loads((root / f"{distro}.metrics.json").read_text())
    return Runs(other, bags, info, metrics)


def _assert_same_numbers(a: Any, b: Any, where: str = "") -> None:
    """``a`` equals ``b`` (JSON-like), numbers to :data:`ATOL`."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for key in a:
            _assert_same_numbers(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same_numbers(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and not isinstance(b, bool) and isinstance(b, int | float):
        assert abs(a - b) <= ATOL, f"{where}: {a!r} != {b!r}"
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def test_the_other_venv_gets_no_ros_libraries_of_this_one() -> None:
    lib = Path(sys.prefix) / "lib" / "python3.11" / "site-packages" / "ros_rclpy.libs"
    env = clean_environment({"LD_LIBRARY_PATH": f"{lib}{os.pathsep}/opt/x/lib",
                             "_ROS_WHEELS_BOOTSTRAP_COMPLETE": "1", "ROS_DOMAIN_ID": "7",
                             "HOME": "/root"})
    assert env == {"LD_LIBRARY_PATH": "/opt/x/lib", "HOME": "/root"}
    assert "LD_LIBRARY_PATH" not in clean_environment({"LD_LIBRARY_PATH": str(lib)})


@pytest.mark.parametrize("msgtype", sorted(set(RFL_TOPIC_TYPES.values())))
def test_the_bags_describe_this_distributions_messages(msgtype: str) -> None:
    """Bags carry the rosbags Kilted typestore's definitions and RIHS01 hashes on every
    distribution: Jazzy's types are the same, field for field, and hash alike.
    """
    import importlib

    from rosbags.typesys import Stores, get_typestore

    package, _, name = msgtype.split("/")
    installed = getattr(importlib.import_module(f"{package}.msg"), name)
    fields = typestore().fielddefs[msgtype][1]
    assert list(installed.get_fields_and_field_types()) == [f[0] for f in fields]
    assert (get_typestore(Stores.ROS2_JAZZY).hash_rihs01(msgtype)
            == typestore().hash_rihs01(msgtype))


def test_this_venv_is_a_supported_distribution() -> None:
    assert HERE in DISTROS, f"rclpy of this venv is {HERE!r}, not one of {DISTROS}"


def test_each_bag_names_its_distribution_and_verifies_here(runs: Runs) -> None:
    for distro, bag in runs.bags.items():
        info = bag_info(bag)
        assert info.ros_distro == distro
        assert info.damage is None
        assert info.topics["/rfl/joint_states"]["count"] == SAMPLES
        assert info.topics["/rfl/voltage"]["count"] == SAMPLES
        assert info.custom_data["controller"] == "R200"


def test_the_other_distribution_reads_and_verifies_both_bags(runs: Runs) -> None:
    for distro, bag in runs.bags.items():
        seen = runs.other_info[distro]
        assert seen["ros_distro"] == distro
        assert seen["topics"] == bag_info(bag).topics
        for part in seen["integrity"]:
            assert part["closed"] and part["summary_crc"] == "ok" and part["data_crc"] == "ok"
            assert part["chunks_verified"] == part["chunks"] > 0 and not part["damaged"]


def test_a_lockstep_run_gives_the_same_samples_on_both(runs: Runs) -> None:
    here, there = read_run(runs.bags[HERE]), read_run(runs.bags[runs.other])
    assert here.n_samples == there.n_samples == SAMPLES
    for field in ("t_s", *SIGNAL_FIELDS):
        assert_allclose(getattr(there, field), getattr(here, field), rtol=0, atol=ATOL,
                        equal_nan=True, err_msg=field)
    assert np.all(np.isfinite(here.theta_deg))


def test_both_distributions_give_the_same_metrics_of_both_bags(runs: Runs) -> None:
    here_bag = read_run(runs.bags[HERE], require_reference=True)
    ours = compute_metrics(here_bag.t_s, here_bag.theta_deg, here_bag.alpha_deg,
                           here_bag.ref_deg, DT_S).to_dict()
    assert len(ours["steps"]) == 2 and ours["n_samples"] == SAMPLES
    for distro, bag in runs.bags.items():
        record = read_run(bag, require_reference=True)
        mine = compute_metrics(record.t_s, record.theta_deg, record.alpha_deg,
                               record.ref_deg, DT_S).to_dict()
        _assert_same_numbers(json.loads(json.dumps(mine)), ours, f"{distro} bag here")
        _assert_same_numbers(runs.other_metrics[distro], ours, f"{distro} bag on {runs.other}")
