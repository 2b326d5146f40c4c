"""Crash-safe bags without ROS: bounded chunks, repair, damaged data.

A copy of the MCAP file taken while the writer is still open is exactly what a SIGKILL leaves
on disk (no footer, no metadata.yaml). The real-process version is in tests/graph/test_faults.py.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from rfl_msgs_tools.bag import BagError, BagWriter, read_run, repair_bag, write_messages
from rfl_msgs_tools.bag import writer as writer_module

STORE = get_typestore(Stores.ROS2_KILTED)
JointState = STORE.types["sensor_msgs/msg/JointState"]
Header = STORE.types["std_msgs/msg/Header"]
Time = STORE.types["builtin_interfaces/msg/Time"]
TOPICS = {"/rfl/joint_states": "sensor_msgs/msg/JointState"}


def _state(k: int) -> object:
    sec, nanosec = divmod(k * 2_000_000, 1_000_000_000)
    return JointState(
        header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=""),
        name=["base", "tip"], position=np.array([0.001 * k, 0.0]),
        velocity=np.zeros(2), effort=np.array([0.5, 0.0]),
    )


def _state_cdr(k: int) -> bytes:
    return bytes(STORE.serialize_cdr(_state(k), TOPICS["/rfl/joint_states"]))


def _killed_copy(bag: Path, dest: Path) -> Path:
    """What the disk holds if the writer of ``bag`` were SIGKILLed now."""
    dest.mkdir()
    for mcap in bag.glob("*.mcap"):
        shutil.copy(mcap, dest / mcap.name)
    assert not (dest / "metadata.yaml").exists()
    return dest


def test_without_flushes_a_killed_writer_loses_everything(tmp_path) -> None:
    with BagWriter(tmp_path / "bag", TOPICS) as writer:  # the 1 MiB chunks only
        for k in range(2000):  # ~0.25 MB: still in the open chunk, in memory
            writer.write("/rfl/joint_states", k * 2_000_000, _state_cdr(k))
        killed = _killed_copy(tmp_path / "bag", tmp_path / "killed")
    with pytest.raises(BagError, match="no channel records"):
        repair_bag(killed, tmp_path / "repaired")


@pytest.mark.parametrize("held", [False, True])
def test_flush_makes_written_messages_survive_a_kill(tmp_path, held) -> None:
    with BagWriter(tmp_path / "bag", TOPICS, held=held) as writer:
        for k in range(1500):
            writer.write("/rfl/joint_states", k * 2_000_000, _state_cdr(k))
            if k % 500 == 499:
                assert writer.flush()
        assert not writer.flush()  # nothing new since the last one
        for k in range(1500, 1600):  # written after the last flush: lost on a kill
            writer.write("/rfl/joint_states", k * 2_000_000, _state_cdr(k))
        killed = _killed_copy(tmp_path / "bag", tmp_path / "killed")
    assert writer.chunks_flushed == 3
    with pytest.raises(BagError, match="repair"):
        read_run(killed)  # standard readers refuse the unclosed bag ...
    out, counts = repair_bag(killed, tmp_path / "repaired")
    assert counts == {"/rfl/joint_states": 1500}  # ... repair recovers every flushed sample
    run = read_run(out)
    np.testing.assert_allclose(run.t_s, 0.002 * np.arange(1500), atol=1e-12)
    # the closed original holds all 1600 and reads normally
    assert read_run(tmp_path / "bag").n_samples == 1600


def test_held_messages_make_the_same_file(tmp_path) -> None:
    """A writer that holds a chunk's messages until the chunk is finished writes the same
    MCAP file, byte for byte, as one that writes each at once (memoryviews taken as bytes).
    """
    files = []
    for held in (False, True):
        bag = tmp_path / f"held_{held}" / "bag"  # one name: the metadata holds it
        bag.parent.mkdir()
        with BagWriter(bag, TOPICS, held=held, custom_data={"run": "same"}) as writer:
            for k in range(12_000):  # past one 1 MiB chunk
                data = bytearray(_state_cdr(k))
                writer.write("/rfl/joint_states", k * 2_000_000, memoryview(data))
                data[4:8] = bytes(4)  # the caller's buffer changes once written
                if k == 3000:
                    writer.flush()
        files.append((bag / "bag_0.mcap").read_bytes())
    assert files[0] == files[1]
    assert read_run(tmp_path / "held_True" / "bag").n_samples == 12_000


def test_chunk_interval_bounds_the_loss_in_time(tmp_path, monkeypatch) -> None:
    """A kill loses only what was written in the last ``chunk_interval_s`` of wall-clock time.

    The writer's clock is a fake one here, so the bound is checked exactly whatever the host's
    load: writes 1 ms apart with stalls of up to 120 ms between some of them, as a busy host
    gives.
    """
    interval = 0.05
    now = [0.0]
    monkeypatch.setattr(writer_module, "time", SimpleNamespace(monotonic=lambda: now[0]))
    gaps = np.random.default_rng(3).choice([0.001, 0.001, 0.001, 0.02, 0.12], size=600)
    times = []
    with BagWriter(tmp_path / "bag", TOPICS, chunk_interval_s=interval) as writer:
        for k, gap in enumerate(gaps):
            now[0] += gap
            times.append(now[0])
            writer.write("/rfl/joint_states", k * 2_000_000, _state_cdr(k))
        killed = _killed_copy(tmp_path / "bag", tmp_path / "killed")
        flushed = writer.chunks_flushed
    _, counts = repair_bag(killed, tmp_path / "repaired")
    recovered = counts["/rfl/joint_states"]
    assert flushed >= int((times[-1] - times[0]) / (interval + max(gaps)))
    assert 0 < recovered < len(times)
    # what is lost was all written less than one interval after the last recovered message
    assert times[-1] - times[recovered - 1] < interval, (recovered, times[recovered - 1:])


def test_bad_chunk_interval(tmp_path) -> None:
    with pytest.raises(BagError, match="chunk_interval_s must be positive"):
        BagWriter(tmp_path / "bag", TOPICS, chunk_interval_s=0.0)


def test_damaged_data_gives_a_bag_error(tmp_path) -> None:
    messages = [("/rfl/joint_states", k * 2_000_000, _state(k)) for k in range(3000)]
    bag = write_messages(tmp_path / "bag", messages)
    mcap = next(bag.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    middle = len(data) // 3
    data[middle:middle + 64] = b"\xff" * 64  # a damaged chunk; footer and index intact
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagError, match=f"{mcap}: chunk 1 of 1 .*: data fails its CRC"):
        read_run(bag)
