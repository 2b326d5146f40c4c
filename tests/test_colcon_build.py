"""``colcon build`` of src/ installs what a ROS 2 user expects (ament_python layout).

colcon is not part of the project's .venv: the test makes a venv of its own with pinned colcon
packages, cached under the system temp folder (one per pin set and interpreter; set
``RFL_COLCON_VENV`` to use another venv that has colcon), builds src/ into pytest's tmp dir and
checks ``install/<pkg>/lib/<pkg>/<executable>`` and ``install/<pkg>/share/<pkg>/...``. Nothing is
written into the work tree. The first run needs PyPI for the venv; later runs reuse it.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src"

#: What `pip install colcon-ros` resolved to (CPython 3.11), pinned in requirements-colcon.txt.
#: colcon-ros brings package.xml parsing (catkin-pkg) and the ament_python build type.
COLCON_REQUIREMENTS = tuple(
    line.strip()
    for line in (REPO / "requirements-colcon.txt").read_text().splitlines()
    if line.strip() and not line.startswith("#")
)
EXECUTABLES = {
    "rfl_plant_sim": ("plant_node",),
    "rfl_reference": ("reference_node",),
    "rfl_inverse_controller": ("controller_node",),
    "rfl_msgs_tools": ("recorder_node", "player_node", "rfl"),
}
SHARED_FILES = (
    "rfl_plant_sim/share/rfl_plant_sim/config/paper_model.yaml",
    "rfl_inverse_controller/share/rfl_inverse_controller/models/lqr.onnx",
)
VENV_TIMEOUT_S = 600.0
BUILD_TIMEOUT_S = 300.0
# Above the project's 300 s default: a cold venv waits on PyPI, and the own timeouts above
# should fire first (they end the process groups they started).
pytestmark = pytest.mark.timeout(1500)
#: Variables that would chain the build onto another workspace or interpreter setup.
_ISOLATE = (
    "PYTHONPATH",
    "PYTHONHOME",
    "VIRTUAL_ENV",
    "AMENT_PREFIX_PATH",
    "COLCON_PREFIX_PATH",
    "CMAKE_PREFIX_PATH",
    "COLCON_HOME",
    "COLCON_DEFAULTS_FILE",
)


def _end_group(proc: subprocess.Popen) -> None:
    """End ``proc`` and anything it left in its process group (its own session)."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            break
        if sig == signal.SIGTERM:
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                continue
            # The leader is gone; give the group's other members a moment to follow.
            time.sleep(0.1)
    if proc.poll() is None:
        proc.wait()


def _run(cmd: list[str], timeout_s: float, **kwargs: object) -> tuple[int, str]:
    """Run ``cmd`` in its own session; return (exit code, combined output)."""
    proc = subprocess.Popen(
        cmd,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
        **kwargs,
    )
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        _end_group(proc)
        out, _ = proc.communicate()
        pytest.fail(f"timed out after {timeout_s:g} s: {' '.join(cmd)}\n{out[-4000:]}")
    finally:
        _end_group(proc)
    return proc.returncode, out


def _clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in _ISOLATE}
    env.update(extra)
    return env


def _colcon_venv() -> Path:
    """Return a venv with colcon: RFL_COLCON_VENV, or the cached one in the temp dir."""
    override = os.environ.get("RFL_COLCON_VENV")
    if override:
        venv = Path(override)
        assert (venv / "bin" / "colcon").is_file(), f"RFL_COLCON_VENV={venv} has no bin/colcon"
        return venv
    key = hashlib.sha256("\n".join((sys.version, *COLCON_REQUIREMENTS)).encode()).hexdigest()[:12]
    venv = Path(tempfile.gettempdir()) / f"rfl-colcon-venv-{key}"
    stamp = venv / ".rfl-colcon-ready"
    with open(f"{venv}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one builder at a time; the others then reuse it
        if not stamp.is_file():
            if venv.exists():
                shutil.rmtree(venv)  # a half-made venv of an interrupted run
            code, out = _run([sys.executable, "-m", "venv", str(venv)], VENV_TIMEOUT_S)
            assert code == 0, f"python -m venv failed:\n{out[-4000:]}"
            code, out = _run(
                [
                    str(venv / "bin" / "python"),
                    "-m",
                    "pip",
                    "install",
                    "--quiet",
                    "--disable-pip-version-check",
                    *COLCON_REQUIREMENTS,
                ],
                VENV_TIMEOUT_S,
                env=_clean_env(),
            )
            assert code == 0, f"pip install of colcon failed:\n{out[-4000:]}"
            stamp.write_text("\n".join(COLCON_REQUIREMENTS) + "\n")
    return venv


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Build src/ with colcon into a tmp workspace and return its install/ folder."""
    venv = _colcon_venv()
    ws = tmp_path_factory.mktemp("colcon_ws")
    leftovers = ("build", "install", "log")
    before = {p for d in (REPO, SRC) for p in (d / name for name in leftovers) if p.exists()}
    code, out = _run(
        [
            str(venv / "bin" / "colcon"),
            "--log-base",
            str(ws / "log"),
            "build",
            "--base-paths",
            str(SRC),
            "--build-base",
            str(ws / "build"),
            "--install-base",
            str(ws / "install"),
        ],
        BUILD_TIMEOUT_S,
        cwd=ws,
        env=_clean_env(COLCON_HOME=str(ws / "colcon_home")),
    )
    assert code == 0, f"colcon build failed:\n{out[-6000:]}"
    for pkg in EXECUTABLES:
        assert f"Finished <<< {pkg}" in out, f"colcon did not build {pkg}:\n{out[-4000:]}"
    after = {p for d in (REPO, SRC) for p in (d / name for name in leftovers) if p.exists()}
    assert after == before, f"colcon wrote into the work tree: {sorted(map(str, after - before))}"
    return ws / "install"


def test_colcon_build_installs_executables_and_data(colcon_install: Path) -> None:
    """Every console script lands in lib/<pkg>/ (ros2 run finds it there), data in share/<pkg>/."""
    for pkg, names in EXECUTABLES.items():
        for name in names:
            exe = colcon_install / pkg / "lib" / pkg / name
            assert exe.is_file(), f"missing {exe}"
            assert os.access(exe, os.X_OK), f"not executable: {exe}"
    for rel in SHARED_FILES:
        assert (colcon_install / rel).is_file(), f"missing {colcon_install / rel}"
    for pkg in EXECUTABLES:
        marker = colcon_install / pkg / "share" / "ament_index" / "resource_index" / "packages"
        assert (marker / pkg).is_file(), f"{pkg} is not registered in the ament index"
        assert (colcon_install / pkg / "share" / pkg / "package.xml").is_file()


def test_the_install_space_has_the_setup_bash_the_readme_sources(
    colcon_install: Path, tmp_path: Path
) -> None:
    """``source install/setup.bash`` puts every package on the ament prefix path."""
    setup = colcon_install / "setup.bash"
    assert setup.is_file(), f"no {setup}: colcon-bash is missing from requirements-colcon.txt"
    code, out = _run(["bash", "-c", f'source "{setup}" && echo "$AMENT_PREFIX_PATH"'], 60,
                     cwd=tmp_path, env=_clean_env())
    assert code == 0, out
    prefixes = out.strip().splitlines()[-1].split(os.pathsep)
    for pkg in EXECUTABLES:
        assert str(colcon_install / pkg) in prefixes, (pkg, prefixes)


def test_installed_packages_find_their_data_through_the_ament_index(
    colcon_install: Path, tmp_path: Path
) -> None:
    """With only the install space on the paths, code and data come from install/, not src/."""
    site = sorted(colcon_install.glob("*/lib/python3*/site-packages"))
    assert len(site) == len(EXECUTABLES), site
    env = _clean_env(
        PYTHONPATH=os.pathsep.join(map(str, site)),
        AMENT_PREFIX_PATH=os.pathsep.join(str(colcon_install / pkg) for pkg in EXECUTABLES),
    )
    probe = (
        "import rfl_plant_sim\n"
        "from rfl_plant_sim.plant.model import paper_model_path\n"
        "from rfl_reference.scenarios import default_scenarios_path\n"
        "from rfl_inverse_controller.policy.exported import resolve_controller\n"
        "for p in (rfl_plant_sim.__file__, paper_model_path(), default_scenarios_path(),\n"
        "          resolve_controller('lqr')):\n"
        "    print(p)\n"
    )
    code, out = _run([sys.executable, "-c", probe], 120, cwd=tmp_path, env=env)
    assert code == 0, out
    paths = [Path(line) for line in out.split()]
    assert len(paths) == 4, out
    for path in paths:
        assert path.is_relative_to(colcon_install), f"{path} is not in the install space"
    rfl = colcon_install / "rfl_msgs_tools" / "lib" / "rfl_msgs_tools" / "rfl"
    code, out = _run([sys.executable, str(rfl), "--help"], 120, cwd=tmp_path, env=env)
    assert code == 0 and "usage: rfl" in out, out
