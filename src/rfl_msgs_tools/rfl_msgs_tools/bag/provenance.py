"""What a bag says about where it came from: ``ros_distro`` and the run's ``custom_data``.

rosbag2 writes ``ros_distro`` and a string map ``custom_data`` into ``metadata.yaml`` and into
the MCAP file's ``rosbag2`` metadata record. An RFL bag's ``custom_data`` holds the run's
provenance (docs/bags.md): the controller and the sha256 of its sidecar and ONNX file, the
scenario, the mode, the plant model file and its sha256, the plant profile (when given), and
the version of the RFL packages that recorded it.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
from collections.abc import Mapping
from pathlib import Path

from rfl_plant_sim.common.rclpy_compat import UNKNOWN, rclpy_distro

__all__ = [
    "PROJECT_PACKAGE",
    "UNKNOWN",
    "file_sha256",
    "project_version",
    "provenance",
    "ros_distro",
    "run_provenance",
]

#: The package whose version is the project's (all four share it).
PROJECT_PACKAGE = "rfl_msgs_tools"
#: Read files in blocks of this size when hashing them, bytes.
HASH_BLOCK = 1 << 20


def ros_distro(environ: Mapping[str, str] | None = None) -> str:
    """The ROS 2 distribution the recording process runs.

    ``ROS_DISTRO`` when set (every sourced ROS 2 install sets it), else the distribution of the
    installed rclpy release (:func:`~rfl_plant_sim.common.rclpy_compat.rclpy_distro`: pip
    wheels set no ``ROS_DISTRO``), else ``unknown``.
    """
    env = os.environ if environ is None else environ
    if env.get("ROS_DISTRO"):
        return str(env["ROS_DISTRO"])
    return rclpy_distro()


def project_version() -> str:
    """The installed version of the RFL packages (``0.1.0``), or ``unknown``."""
    try:
        return importlib.metadata.version(PROJECT_PACKAGE)
    except importlib.metadata.PackageNotFoundError:
        return UNKNOWN


def file_sha256(path: str | Path) -> str:
    """The sha256 of a file, hex."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for block in iter(lambda: fh.read(HASH_BLOCK), b""):
            digest.update(block)
    return digest.hexdigest()


def provenance(
    *,
    controller: str = "",
    sidecar: str | Path | None = None,
    onnx: str | Path | None = None,
    scenario: str = "",
    mode: str = "",
    model_file: str | Path | None = None,
    profile: str = "",
    profile_file: str | Path | None = None,
) -> dict[str, str]:
    """A bag's ``custom_data``: the given fields, the files' sha256, the project version.

    Fields that are empty or None are left out; ``project_version`` is always there.

    Parameters
    ----------
    controller
        The controller's name (``lqr``, an outside controller's name).
    sidecar, onnx
        The controller's sidecar ``.json`` and ONNX file (hashed).
    scenario
        The reference scenario's name.
    mode
        ``lockstep`` or ``realtime``.
    model_file
        The plant model YAML (hashed).
    profile, profile_file
        The plant profile's name and its file (hashed).

    Returns
    -------
    dict
        String keys and values, as rosbag2's ``custom_data`` holds them.
    """
    data = {
        "controller": controller,
        "controller_sidecar_sha256": file_sha256(sidecar) if sidecar else "",
        "controller_onnx_sha256": file_sha256(onnx) if onnx else "",
        "scenario": scenario,
        "mode": mode,
        "model_file": Path(model_file).name if model_file else "",
        "model_sha256": file_sha256(model_file) if model_file else "",
        "profile": profile,
        "profile_sha256": file_sha256(profile_file) if profile_file else "",
        "project_version": project_version(),
    }
    return {k: str(v) for k, v in data.items() if v}


def run_provenance(
    *, controller: str, scenario: str, mode: str, model_file: str, profile: str
) -> tuple[dict[str, str], list[str]]:
    """:func:`provenance` of a run named the way the recorder's parameters name it.

    Parameters
    ----------
    controller
        A shipped controller name or a sidecar path (its sidecar and ONNX file are hashed);
        anything else (an outside controller) is recorded by name. ``""``: none.
    scenario, mode
        Recorded as they are.
    model_file
        The plant model file (hashed); ``""``: none.
    profile
        A shipped plant profile name or a profile file (hashed); ``""``: none.

    Returns
    -------
    tuple
        The ``custom_data``, and notes on what could only be recorded by name (to log).
    """
    from rfl_inverse_controller.policy.exported import Sidecar, resolve_controller
    from rfl_plant_sim.common.errors import RflError
    from rfl_plant_sim.plant.profile import profile_path

    notes: list[str] = []
    name, sidecar, onnx = controller, None, None
    if controller:
        try:
            sidecar = resolve_controller(controller)
            loaded = Sidecar.read(sidecar)
            name, onnx = loaded.name, sidecar.parent / loaded.onnx_file
        except RflError as exc:
            notes.append(f"controller {controller!r} recorded by name ({exc})")
            sidecar = None
    profile_file = None
    if profile:
        try:
            profile_file = profile_path(profile)
        except RflError as exc:
            notes.append(f"profile {profile!r} recorded by name ({exc})")
    profile_name = Path(profile).stem if profile and Path(profile).is_file() else profile
    data = provenance(controller=name, sidecar=sidecar, onnx=onnx, scenario=scenario,
                      mode=mode, model_file=model_file or None, profile=profile_name,
                      profile_file=profile_file)
    return data, notes
