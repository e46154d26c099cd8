"""Bags written, cut and read back (no rclpy): stamps from CDR bytes, schemas, the writer's crash
bound, recovery, and the invariants on hand-built runs.

Messages are rosgraph_msgs/Clock written by hand: the 4-byte CDR encapsulation header then
int32 sec + uint32 nanosec, which is the whole message."""

from __future__ import annotations

import shutil
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from readhesion_analysis.invariants import check_invariants, torque_cmd_violations
from readhesion_analysis.reader import RecordedRun, TopicData, read_bag
from readhesion_recording.bag import (
    BagError,
    BagTruncatedError,
    BagWriter,
    message_definition,
    stamp_ns,
    type_hash,
)
from readhesion_recording.recovery import recover_bag, scan_mcap

MS = 1_000_000
CLOCK = "rosgraph_msgs/msg/Clock"


def clock_cdr(t_ns: int, big_endian: bool = False) -> bytes:
    sec, nsec = divmod(t_ns, 1_000_000_000)
    if big_endian:
        return b"\x00\x00\x00\x00" + struct.pack(">iI", sec, nsec)
    return b"\x00\x01\x00\x00" + struct.pack("<iI", sec, nsec)


def test_stamp_is_read_from_the_cdr_bytes() -> None:
    assert stamp_ns(clock_cdr(3_004_000_000)) == 3_004_000_000
    assert stamp_ns(clock_cdr(1_000_000_001, big_endian=True)) == 1_000_000_001
    assert stamp_ns(b"\x00\x01\x00\x00" + struct.pack("<iI", -1, 0)) == 0  # MCAP times unsigned


def test_schema_carries_each_dependency_once_and_hashes_like_rosbags() -> None:
    """rosbags re-derives the RIHS01 hash from our schema text; equal to the hash the message
    generator stored means the text holds the full, correct definition tree."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    name = "readhesion_msgs/msg/WheelsetState"
    text = message_definition(name)
    headers = [line for line in text.splitlines() if line.startswith("MSG: ")]
    assert headers == ["MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]
    assert text.count("\n" + "=" * 80 + "\n") == 2
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, name))
    assert store.hash_rihs01(name) == type_hash(name)


def write_clock(path: Path, steps: int, close: bool = True, **kwargs: Any) -> BagWriter:
    writer = BagWriter(path, **kwargs)
    cid = writer.add_channel("/clock", CLOCK)
    for k in range(steps):
        writer.write(cid, k * MS, clock_cdr(k * MS))
    if close:
        writer.close()
    return writer


def crash_copy(writer: BagWriter, dest: Path) -> Path:
    """What a kill -9 now leaves: the bytes already handed to the OS, no metadata.yaml."""
    dest.mkdir()
    shutil.copy(writer.mcap_path, dest / f"{dest.name}_0.mcap")
    return dest


@pytest.mark.parametrize("steps", [1, 99, 100, 101, 250, 777])
def test_crash_loses_at_most_one_chunk_period(tmp_path: Path, steps: int) -> None:
    """Default chunks close once they span 100 ms of log time, so a crash after `steps` 1 ms
    messages loses fewer than 101 of them, and what recover salvages is a gapless prefix."""
    writer = write_clock(tmp_path / "live", steps, close=False)
    bag = crash_copy(writer, tmp_path / "crashed")
    with pytest.raises(BagTruncatedError, match="truncated"):
        read_bag(bag)
    mcap = next(bag.glob("*.mcap"))
    before = mcap.read_bytes()
    try:
        report = recover_bag(bag)
    except BagError as exc:  # no chunk closed yet: refused, the bag left as it was
        assert "nothing readable to salvage" in str(exc) and steps <= 100
        assert mcap.read_bytes() == before
        writer.close()
        return
    salvaged = report.counts.get("/clock", 0)
    assert salvaged > 0 and steps - salvaged <= 100
    run = read_bag(bag)
    assert np.array_equal(run["/clock"].stamp_ns, np.arange(salvaged) * MS)
    writer.close()


def test_recover_skips_a_damaged_chunk_and_keeps_the_rest(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    write_clock(bag, 1000, custom_data={"scenario": "S7"})
    mcap = bag / "bag_0.mcap"
    data = bytearray(mcap.read_bytes())
    # chunk j holds 101 j .. 101 j + 100 ms (it closes once it spans 100 ms): 450 is in 404..504
    hit = data.index(clock_cdr(450 * MS))
    data[hit + 4 : hit + 8] = b"\xff\xff\xff\x7f"
    cut = len(data) - 200  # and lose the summary/footer
    (bag / "metadata.yaml").unlink()
    mcap.write_bytes(bytes(data[:cut]))
    report = recover_bag(bag)
    assert report.bad_chunks == 1 and report.counts == {"/clock": 899}
    stamps = read_bag(bag)["/clock"].stamp_ns
    assert np.array_equal(stamps, np.r_[np.arange(404), np.arange(505, 1000)] * MS)
    assert (bag / "bag_0.mcap.truncated").is_file()
    assert read_bag(bag).custom_data["scenario"] == "S7"  # from the MCAP's Metadata record


def test_complete_bag_is_left_alone(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    write_clock(bag, 10)
    before = (bag / "bag_0.mcap").read_bytes()
    report = recover_bag(bag)
    assert report.already_complete and report.counts == {"/clock": 10}
    assert (bag / "bag_0.mcap").read_bytes() == before


def test_chunk_size_limit_and_summary(tmp_path: Path) -> None:
    """A 1 KiB chunk limit with 43-byte message records (9 record header + 22 message header +
    12 CDR): a chunk closes after the message written at offset >= 1024, i.e. after 25
    messages, so 300 messages make 12 chunks."""
    bag = tmp_path / "small"
    write_clock(bag, 300, chunk_bytes=1024)
    scan = scan_mcap(bag / "small_0.mcap")
    assert scan.complete and scan.messages == 300
    assert scan.chunks == 12


def test_message_index_sorted_when_log_times_arrive_out_of_order(tmp_path: Path) -> None:
    """The writer grows each channel's index as messages come; a channel whose log times came
    out of order within a chunk is sorted at flush, so the mcap reader's index-ordered
    iteration yields them by time, and the chunk's time range covers them all."""
    from mcap.reader import make_reader

    writer = BagWriter(tmp_path / "unordered")
    late, steady = writer.add_channel("/late", CLOCK), writer.add_channel("/steady", CLOCK)
    for t in (10, 30, 20, 40, 5):
        writer.write(late, t * MS, clock_cdr(t * MS))
        writer.write(steady, t * MS + 1, clock_cdr(t * MS + 1))
    writer.close()
    with writer.mcap_path.open("rb") as f:
        reader = make_reader(f)
        times = [(c.topic, m.log_time) for _, c, m in reader.iter_messages(log_time_order=True)]
        (chunk,) = reader.get_summary().chunk_indexes
    assert [t for topic, t in times if topic == "/late"] == [
        5 * MS,
        10 * MS,
        20 * MS,
        30 * MS,
        40 * MS,
    ]
    assert (chunk.message_start_time, chunk.message_end_time) == (5 * MS, 40 * MS + 1)


def run_of(**topics: dict[str, np.ndarray]) -> RecordedRun:
    out = {}
    for name, fields in topics.items():
        stamps = np.asarray(fields.pop("stamp_ns"), dtype=np.int64)
        topic = "/" + name.replace("__", "/")
        out[topic] = TopicData(topic, "x/msg/Y", stamps, stamps, fields)
    return RecordedRun(Path("memory"), out)


def test_step_invariants_on_the_common_span() -> None:
    """/clock starts 5 steps early (outside the common span: fine); /plant/motor_state lacks
    step 12 and repeats step 14."""
    grid = np.arange(5, 25) * MS
    motor = np.r_[grid[:7], grid[8:10], grid[9:]]
    run = run_of(
        clock={"stamp_ns": np.arange(25) * MS},
        plant__motor_state={"stamp_ns": motor, "i_d": np.zeros(motor.size)},
    )
    report = check_invariants(run, expected_topics=["/clock", "/plant/motor_state"])
    assert report.span_start_ns == 5 * MS and report.span_end_ns == 24 * MS
    assert report.per_step["/clock"].ok
    bad = report.per_step["/plant/motor_state"]
    assert (bad.gaps, bad.duplicates, bad.off_grid) == (1, 1, 0)
    assert not report.passed


def test_non_finite_and_torque_violations() -> None:
    grid = np.arange(4) * MS
    run = run_of(
        controller__torque_command={
            "stamp_ns": grid,
            "command": np.array([1.0, 2.0 + 1e-12, np.nan, 5.0]),
            "driver_demand": np.array([1.0, 2.0, 3.0, 4.0]),
        }
    )
    report = check_invariants(run, expected_topics=[])
    assert report.torque_cmd_violations == 2  # the NaN and 5 > 4; 1e-12 over is rounding
    assert report.non_finite == {"/controller/torque_command command": 1}
    assert torque_cmd_violations(np.array([np.inf]), np.array([np.inf])) == 1
