"""Recovery of cut bags on mcap's StreamReader (no rclpy).

The bags are written by BagWriter with two topics (rosgraph_msgs/Clock and std_msgs/Float64,
CDR by hand) in 20 ms chunks, then cut. What a cut file holds is known from the complete one:
every chunk that ends before the cut (the complete file's chunk index says where each ends),
so the recovered messages must be exactly those, in log-time order."""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk

from readhesion_recording.bag import BagError, BagWriter
from readhesion_recording.recovery import recover_bag, scan_mcap

MS = 1_000_000
STEPS = 500


def clock_cdr(t_ns: int) -> bytes:
    return b"\x00\x01\x00\x00" + struct.pack("<iI", *divmod(t_ns, 1_000_000_000))


def float64_cdr(value: float) -> bytes:
    return b"\x00\x01\x00\x00" + struct.pack("<d", value)


def write_bag(path: Path) -> Path:
    """A complete bag folder, STEPS steps of /clock and /value, 20 ms chunks."""
    with BagWriter(path, chunk_period_ns=20 * MS, custom_data={"scenario": "S7"}) as writer:
        clock = writer.add_channel("/clock", "rosgraph_msgs/msg/Clock")
        value = writer.add_channel("/value", "std_msgs/msg/Float64")
        for k in range(STEPS):
            writer.write(clock, k * MS, clock_cdr(k * MS), publish_time_ns=k * MS + 7)
            writer.write(value, k * MS, float64_cdr(0.5 * k), publish_time_ns=k * MS + 9)
    return path / f"{path.name}_0.mcap"


def messages_of(mcap: Path) -> list[tuple[str, int, int, bytes]]:
    """(topic, log time, publish time, data) in log-time order, by mcap's indexed reader."""
    with open(mcap, "rb") as f:
        return [
            (channel.topic, m.log_time, m.publish_time, bytes(m.data))
            for _, channel, m in make_reader(f).iter_messages(log_time_order=True)
        ]


def chunk_indexes(mcap: Path) -> list[Any]:
    """The complete file's chunk indexes (where each chunk starts and how long it is)."""
    with open(mcap, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return sorted(summary.chunk_indexes, key=lambda index: index.chunk_start_offset)


def cut_point(mcap: Path, where: str) -> int:
    """Byte offsets to cut at: half the file, inside the first chunk, exactly after the
    fourth chunk (its message indexes cut off), inside the summary section."""
    indexes = chunk_indexes(mcap)
    size = mcap.stat().st_size
    return {
        "half": size // 2,
        "first chunk": indexes[0].chunk_start_offset + indexes[0].chunk_length // 2,
        "chunk end": indexes[3].chunk_start_offset + indexes[3].chunk_length,
        "summary": size - 50,
        "complete": size,
    }[where]


def expected_after_cut(mcap: Path, cut: int) -> list[tuple[str, int, int, bytes]]:
    """The messages of the complete file's chunks that end at or before byte ``cut``."""
    with open(mcap, "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        topics = {cid: c.topic for cid, c in summary.channels.items()}
        kept = []
        for index in chunk_indexes(mcap):
            if index.chunk_start_offset + index.chunk_length > cut:
                continue
            f.seek(index.chunk_start_offset + 9)  # after the record's opcode and length
            for record in breakup_chunk(Chunk.read(ReadDataStream(f)), validate_crc=True):
                if isinstance(record, Message):
                    m = record
                    kept.append((topics[m.channel_id], m.log_time, m.publish_time, bytes(m.data)))
    return sorted(kept, key=lambda item: (item[1], item[0]))


def cut_copy(mcap: Path, dest: Path, cut: int) -> Path:
    """A bag folder holding the first ``cut`` bytes of ``mcap`` and no metadata.yaml."""
    dest.mkdir()
    (dest / f"{dest.name}_0.mcap").write_bytes(mcap.read_bytes()[:cut])
    return dest


CUTS = ("half", "first chunk", "chunk end", "summary")


@pytest.mark.parametrize("where", CUTS)
def test_recover_keeps_exactly_the_chunks_before_the_cut(tmp_path: Path, where: str) -> None:
    """Half a bag (and other cuts): the repaired bag holds every message of the complete chunks
    before the cut and no other, with log and publish times and bytes as written."""
    mcap = write_bag(tmp_path / "full")
    cut = cut_point(mcap, where)
    bag = cut_copy(mcap, tmp_path / "cut", cut)
    expected = expected_after_cut(mcap, cut)
    if not expected:  # nothing to save: refused, the bag left exactly as it was
        before = (bag / "cut_0.mcap").read_bytes()
        with pytest.raises(BagError, match="nothing readable to salvage"):
            recover_bag(bag)
        assert (bag / "cut_0.mcap").read_bytes() == before
        assert sorted(p.name for p in bag.iterdir()) == ["cut_0.mcap"]
        assert where == "first chunk"
        return
    report = recover_bag(bag)
    assert not report.already_complete
    assert sorted(messages_of(bag / "cut_0.mcap"), key=lambda m: (m[1], m[0])) == expected
    assert sum(report.counts.values()) == len(expected)
    assert (bag / "cut_0.mcap.truncated").stat().st_size == cut
    # A chunk closes after the message that makes it span 20 ms: the first holds /clock 0..20 ms
    # and /value 0..19 ms (41 messages), each later one 40 (/value from the step the previous
    # chunk's /clock ended on).
    counts = {"first chunk": 0, "chunk end": 41 + 3 * 40, "summary": 2 * STEPS}
    if where in counts:
        assert len(expected) == counts[where]
    else:
        assert 0 < len(expected) < 2 * STEPS and report.reason.endswith("is cut off")


def test_scan_reports_a_damaged_chunk_and_reads_on(tmp_path: Path) -> None:
    """One value byte changed in the chunk holding step 250: its CRC no longer matches, the
    chunk is skipped, the later chunks are still read."""
    mcap = write_bag(tmp_path / "full")
    data = bytearray(mcap.read_bytes())
    hit = data.index(float64_cdr(0.5 * 250))
    data[hit + 5] ^= 0xFF
    mcap.write_bytes(bytes(data))
    scan = scan_mcap(mcap)
    assert scan.complete and scan.bad_chunks == 1
    assert scan.messages == 2 * STEPS - 40  # a later chunk holds 40 messages (see above)


def test_complete_bag_scan_and_metadata(tmp_path: Path) -> None:
    mcap = write_bag(tmp_path / "full")
    scan = scan_mcap(mcap)
    assert scan.complete and scan.bad_chunks == 0 and scan.messages == 2 * STEPS
    assert scan.metadata["custom_data"] == {"scenario": "S7"}
    assert {c.topic for c in scan.channels.values()} == {"/clock", "/value"}
    assert {s.name for s in scan.schemas.values()} == {
        "rosgraph_msgs/msg/Clock",
        "std_msgs/msg/Float64",
    }


def test_not_an_mcap_file(tmp_path: Path) -> None:
    path = tmp_path / "x.mcap"
    path.write_bytes(b"not an mcap file at all")
    scan = scan_mcap(path)
    assert not scan.complete and scan.reason == "no MCAP magic" and scan.messages == 0
