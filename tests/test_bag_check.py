"""`readhesion check` on bags built with the project's writer (no DDS needed: messages are
serialised with rclpy.serialization; the module still holds its own ROS domain, so nothing it
might start could talk to another test's graph).

A clean synthetic run passes; each defect the invariants of KPIS.md name (a NaN/inf, a gap, a
duplicate stamp, a command above the demand) fails with exit 1 and is named in kpis.json; an
unreadable bag (missing topic, corrupted bytes, truncated file, not a bag) exits 2 with one
line on stderr."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from rclpy.serialization import serialize_message

from readhesion_analysis.invariants import DEFAULT_EXPECTED_TOPICS
from readhesion_bringup.cli import main as cli_main
from readhesion_common.topics import BY_NAME, STEP_NS
from readhesion_recording.bag import BagWriter
from readhesion_recording.recorder import synthetic_message

pytestmark = pytest.mark.ros
STEPS = 300
Mutate = Callable[[str, int, Any], "Any | None"]


@pytest.fixture(autouse=True, scope="module")
def _own_domain(ros_domain):  # type: ignore[no-untyped-def]
    yield ros_domain


def make_bag(path: Path, mutate: Mutate | None = None, topics=DEFAULT_EXPECTED_TOPICS) -> Path:  # type: ignore[no-untyped-def]
    """STEPS steps of every topic; ``mutate(topic, step, msg)`` may edit a message or return
    None to drop it. Log time = the message stamp, as the recorder writes it."""
    with BagWriter(path) as writer:
        ids = {name: writer.add_channel(name, BY_NAME[name].type) for name in topics}
        for step in range(STEPS):
            for name in topics:
                msg = synthetic_message(BY_NAME[name].type, step)
                if mutate is not None:
                    msg = mutate(name, step, msg)
                    if msg is None:
                        continue
                writer.write_stamped(ids[name], serialize_message(msg), 0)
    return path


def check(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    code = cli_main(["check", *args])
    return code, capsys.readouterr().err


def kpis(bag: Path) -> dict[str, Any]:
    return json.loads((bag / "kpis.json").read_text())


def test_clean_run_passes_and_writes_kpis_json(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    bag = make_bag(tmp_path / "clean")
    code, err = check(capsys, str(bag))
    assert code == 0, err
    data = kpis(bag)
    assert data["invariants"] is True and data["torque_cmd_violations"] == 0
    assert data["message_counts"] == {name: STEPS for name in DEFAULT_EXPECTED_TOPICS}
    details = data["invariant_details"]
    assert details["span_start_ns"] == 0 and details["span_end_ns"] == (STEPS - 1) * STEP_NS
    assert all(c["ok"] and c["messages"] == STEPS for c in details["per_step"].values())
    assert "kpis" in data  # readhesion_analysis.kpis is present in this checkout


def set_field(topic: str, step: int, name: str, value: Any) -> Mutate:
    def mutate(t: str, k: int, msg: Any) -> Any:
        if t == topic and k == step:
            setattr(msg, name, value)
        return msg

    return mutate


@pytest.mark.parametrize(
    ("mutate", "problem"),
    [
        (set_field("/plant/motor_state", 50, "i_d", math.nan), "/plant/motor_state i_d"),
        (set_field("/estimator/torsion", 7, "innovation", -math.inf), "/estimator/torsion"),
        (set_field("/encoder/pulses", 9, "edge_times", [0.0, math.inf]), "edge_times"),
        (set_field("/controller/torque_command", 120, "command", 1e6), "torque command"),
    ],
    ids=["nan", "inf", "inf-in-sequence", "command-above-demand"],
)
def test_bad_values_fail_the_invariants(tmp_path: Path, capsys, mutate, problem) -> None:  # type: ignore[no-untyped-def]
    bag = make_bag(tmp_path / "bad", mutate)
    code, _ = check(capsys, str(bag))
    assert code == 1
    data = kpis(bag)
    assert data["invariants"] is False
    assert any(problem in p for p in data["invariant_details"]["problems"])
    if "torque" in problem:
        assert data["torque_cmd_violations"] == 1


def drop(topic: str, step: int) -> Mutate:
    return lambda t, k, msg: None if (t == topic and k == step) else msg


def restamp(topic: str, step: int, stamp_ns: int) -> Mutate:
    def mutate(t: str, k: int, msg: Any) -> Any:
        if t == topic and k == step:
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        return msg

    return mutate


@pytest.mark.parametrize(
    ("mutate", "key", "count"),
    [
        (drop("/encoder/wheel_speed", 100), "gaps", 1),
        (restamp("/detector/vibration", 101, 100 * STEP_NS), "duplicates", 1),
        (restamp("/plant/motor_state", 30, 30 * STEP_NS + 1), "off_grid", 1),
    ],
    ids=["gap", "duplicate", "off-grid-by-1ns"],
)
def test_stamp_defects_fail_the_invariants(tmp_path: Path, capsys, mutate, key, count) -> None:  # type: ignore[no-untyped-def]
    """Integer-ns stamps: even 1 ns off the 1 ms grid is caught."""
    bag = make_bag(tmp_path / "stamps", mutate)
    code, _ = check(capsys, str(bag))
    assert code == 1
    per_step = kpis(bag)["invariant_details"]["per_step"]
    bad = {name: c for name, c in per_step.items() if not c["ok"]}
    assert len(bad) == 1 and next(iter(bad.values()))[key] == count


def one_line_error(capsys, *args: str) -> str:  # type: ignore[no-untyped-def]
    code, err = check(capsys, *args)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_missing_topic_is_a_one_line_error(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    topics = [t for t in DEFAULT_EXPECTED_TOPICS if t != "/detector/vibration"]
    bag = make_bag(tmp_path / "missing", topics=topics)
    assert "missing topic /detector/vibration" in one_line_error(capsys, str(bag))
    extra = one_line_error(capsys, str(bag), "--expected-topics", "/clock", "/nope")
    assert "missing topic /nope" in extra


def test_corrupted_and_truncated_files_are_one_line_errors(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    bag = make_bag(tmp_path / "damaged")
    mcap = bag / "damaged_0.mcap"
    data = bytearray(mcap.read_bytes())
    inside = data.index(b"wheelset_model-3")  # a string inside a chunk's messages
    data[inside : inside + 16] = bytes(16)  # the chunk's CRC no longer matches
    mcap.write_bytes(bytes(data))
    assert "corrupted" in one_line_error(capsys, str(bag))

    cut = make_bag(tmp_path / "cut")
    mcap = cut / "cut_0.mcap"
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    line = one_line_error(capsys, str(cut))
    assert "truncated" in line and "recover" in line
    assert "truncated" in one_line_error(capsys, str(mcap))  # the bare file too


def test_not_a_bag_and_no_such_path(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    (tmp_path / "empty").mkdir()
    assert "not a bag" in one_line_error(capsys, str(tmp_path / "empty"))
    text = tmp_path / "notes.mcap"
    text.write_text("hello, not an MCAP file\n")
    assert "not a bag" in one_line_error(capsys, str(text))
    assert "no such file" in one_line_error(capsys, str(tmp_path / "absent"))


def test_check_command_line_exit_status(tmp_path: Path) -> None:
    """The real command line (a fresh interpreter): status 1 on a gap, --json honoured."""
    bag = make_bag(tmp_path / "gap", drop("/clock", 10))
    out = tmp_path / "figures.json"
    proc = subprocess.run(
        [sys.executable, "-m", "readhesion_bringup.cli", "check", str(bag), "--json", str(out)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 1, proc.stderr
    assert "invariants: FAIL" in proc.stdout
    assert json.loads(out.read_text())["invariant_details"]["per_step"]["/clock"]["gaps"] == 1


def test_vectorised_decoding_equals_rosbags_deserializer(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """read_bag decodes each topic's CDR for all messages at once; forcing its per-message
    fallback (rosbags' deserializer) must give identical arrays, dtypes, strings and the
    variable-length sequences (0, 1, 2 elements: CDR aligns a float64 sequence only when
    it has elements)."""
    import numpy as np

    from readhesion_analysis import reader as bag_module

    path = make_bag(tmp_path / "both")
    fast = bag_module.read_bag(path)

    def unsupported(*_args: object) -> None:
        raise bag_module.UnsupportedError("forced")

    monkeypatch.setattr(bag_module, "decode_columns", unsupported)
    slow = bag_module.read_bag(path)
    assert fast.counts() == slow.counts()
    for name, a in fast.topics.items():
        b = slow.topics[name]
        assert a.fields.keys() == b.fields.keys()
        for key in a.fields:
            assert a.fields[key].dtype == b.fields[key].dtype, (name, key)
            assert np.array_equal(a.fields[key], b.fields[key]), (name, key)
        assert a.strings == b.strings
        for key, seqs in a.sequences.items():
            assert [s.tolist() for s in seqs] == [s.tolist() for s in b.sequences[key]]
            assert {s.dtype for s in seqs} <= {b.sequences[key][0].dtype}
    assert {len(s) for s in fast["/encoder/pulses"].sequences["edge_times"]} == {0, 1, 2}
