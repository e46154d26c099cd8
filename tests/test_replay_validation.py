"""`replay` checks what it reads (every chunk's CRC and size), refuses a damaged or non-MCAP
bag with one line or, with --skip-damaged, replays the rest with a warning; it runs in the
ROS domain the user names. `recover` with nothing to save leaves the bag as it was."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message

from readhesion_bringup.cli import main as cli_main
from readhesion_common.topics import BY_NAME
from readhesion_recording.bag import BagWriter
from readhesion_recording.recorder import synthetic_message
from readhesion_recording.replay import load_steps

TOPIC = "/encoder/wheel_speed"
STEPS = 3000


def make_bag(path: Path) -> Path:
    with BagWriter(path) as writer:
        cid = writer.add_channel(TOPIC, BY_NAME[TOPIC].type)
        for step in range(STEPS):
            msg = synthetic_message(BY_NAME[TOPIC].type, step)
            writer.write_stamped(cid, serialize_message(msg), 0)
    return path


def chunks(mcap: Path) -> list[tuple[int, int]]:
    """(offset, length) of every Chunk record (opcode 0x06) before the summary."""
    data = mcap.read_bytes()
    pos, out = 8, []
    while pos + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, pos)
        if opcode == 0x06:
            out.append((pos, length))
        if opcode == 0x02:  # DataEnd
            break
        pos += 9 + length
    return out


def damage_middle_chunk(bag: Path) -> int:
    mcap = next(bag.glob("*.mcap"))
    found = chunks(mcap)
    assert len(found) >= 3, "the test needs a bag of several chunks"
    offset, length = found[len(found) // 2]
    data = bytearray(mcap.read_bytes())
    data[offset + 9 + length - 50] ^= 0xFF  # inside the chunk's records
    mcap.write_bytes(bytes(data))
    return len(found)


def test_damaged_chunk_is_refused_or_skipped_with_a_warning(tmp_path: Path) -> None:
    bag = make_bag(tmp_path / "bag")
    whole = load_steps(bag)
    assert len(whole.steps) == STEPS and whole.warnings == []
    n_chunks = damage_middle_chunk(bag)
    with pytest.raises(ValueError, match=r"1 damaged chunk\(s\) \(CRC or size mismatch\): refused"):
        load_steps(bag)
    rest = load_steps(bag, skip_damaged=True)
    assert len(rest.warnings) == 1 and "skipped" in rest.warnings[0]
    lost = STEPS - len(rest.steps)
    assert 0 < lost <= 2 * STEPS / n_chunks  # about one chunk's worth, nothing else


@pytest.mark.ros
def test_replay_verb_refuses_damaged_and_non_mcap_bags_with_one_line(
    tmp_path: Path, capsys, ros_domain
) -> None:
    bag = make_bag(tmp_path / "bag")
    damage_middle_chunk(bag)
    assert cli_main(["replay", str(bag)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "damaged chunk" in err[0] and "--skip-damaged" in err[0]
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x00" * 4096)
    assert cli_main(["replay", str(junk)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"readhesion replay: {junk}: not an MCAP file"]


@pytest.mark.ros
def test_replay_runs_in_the_domain_given(tmp_path: Path, capfd, ros_domain) -> None:
    """(capfd: the EventsExecutor enables faulthandler on the real stderr.)"""
    bag = make_bag(tmp_path / "bag")
    damage_middle_chunk(bag)
    code = cli_main(["replay", str(bag), "--skip-damaged", "--domain", str(ros_domain.domain_id)])
    assert code == 0
    out = capfd.readouterr()
    assert f"on ROS domain {ros_domain.domain_id}" in out.out
    assert "warning:" in out.err and "skipped" in out.err


def test_recover_with_nothing_to_save_leaves_the_bag_alone(tmp_path: Path, capsys) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    mcap = bag / "bag_0.mcap"
    mcap.write_bytes(b"\x89MCAP0\r\n" + b"\x06" + b"\xff" * 8)  # magic, then a cut header
    before = mcap.read_bytes()
    assert cli_main(["recover", str(bag)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nothing readable to salvage" in err[0]
    assert mcap.read_bytes() == before
    assert sorted(p.name for p in bag.iterdir()) == ["bag_0.mcap"]
