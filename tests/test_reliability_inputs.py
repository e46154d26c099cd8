"""Every verb, every input: one line naming the problem, a documented exit code, bounded time
and memory (README, Robustness). Real files, real subprocesses of `scripts/readhesion`."""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import pytest

from readhesion_bringup.cli import EXIT_CODES, error_line
from readhesion_bringup.scenario import (
    MAX_EXPANDED_NODES,
    ScenarioError,
    load_scenario,
    scenario_from_dict,
    short_repr,
)
from readhesion_common import domains

ROOT = Path(__file__).resolve().parents[1]
CLI = str(ROOT / "scripts" / "readhesion")
TABLE = "creepage, mu\n0.0, 0.0\n0.01, 0.3\n0.1, 0.25\n"


def cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([CLI, *args], capture_output=True, text=True, timeout=timeout)


def one_line(proc: subprocess.CompletedProcess[str]) -> str:
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    return lines[0]


def _bomb(levels: int, width: int = 10) -> str:
    """A 'billion laughs' document: ``width ** levels`` leaves from a few hundred bytes."""
    lines = ["name: bomb", "a0: &a0 [x]"]
    for i in range(1, levels + 1):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]")
    return "\n".join(lines) + "\n"


# ---- scenario files ------------------------------------------------------------------------


def test_exponent_without_dot_or_sign_is_a_float(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("name: e\nwheelset: {damping: 1.0e3}\ndetector: {threshold: 1e-3}\n")
    s = load_scenario(str(path))
    assert s.shaft_damping == 1000.0 and s.detector_threshold == 1e-3
    with pytest.raises(ScenarioError, match=r"wheelset.damping = 'fast': must be float"):
        scenario_from_dict({"name": "e", "wheelset": {"damping": "fast"}})


def test_contact_table_is_found_next_to_the_scenario_file(tmp_path: Path, monkeypatch) -> None:
    folder = tmp_path / "cases"
    folder.mkdir()
    (folder / "wet.csv").write_text(TABLE)
    path = folder / "s.yaml"
    path.write_text("name: t\ncontact:\n  both: [{t: 0.0, law: 'table:wet.csv'}]\n")
    monkeypatch.chdir(tmp_path)  # not the scenario's folder
    s = load_scenario(str(path))
    assert s.contact_left[0].law == f"table:{(folder / 'wet.csv').resolve()}"


@pytest.mark.parametrize(
    ("law", "message"),
    [
        ("table:missing.csv", r"contact.left\[0\].law = 'table:missing.csv': contact table .*"),
        ("table:.", r"contact.left\[0\].law = 'table:.': .* is a directory, not a CSV file"),
    ],
)
def test_bad_contact_table_names_the_field(tmp_path: Path, law: str, message: str) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(f"name: t\ncontact:\n  both: [{{t: 0.0, law: '{law}'}}]\n")
    with pytest.raises(ScenarioError, match=message):
        load_scenario(str(path))


def test_alias_bomb_is_refused_up_front_in_bounded_time(tmp_path: Path) -> None:
    path = tmp_path / "bomb.yaml"
    path.write_text(_bomb(9))  # 10**9 leaves
    assert path.stat().st_size < 1000
    started = time.perf_counter()
    with pytest.raises(ScenarioError, match=f"more than {MAX_EXPANDED_NODES} YAML nodes"):
        load_scenario(str(path))
    assert time.perf_counter() - started < 5.0  # the unbounded load ran for about a minute


def test_a_legitimate_alias_is_still_accepted(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(
        "name: shared\ncontact:\n"
        "  left: &s [{t: 0.0, law: group1_good}, {t: 2.0, law: group1_poor}]\n  right: *s\n"
    )
    s = load_scenario(str(path))
    assert s.contact_left == s.contact_right and len(s.contact_left) == 2


def test_oversized_and_binary_files_are_refused_unread(tmp_path: Path) -> None:
    big = tmp_path / "big.yaml"
    big.write_bytes(b"name: big\n" + b"# pad\n" * 300_000)
    with pytest.raises(ScenarioError, match="bytes, more than the 1048576 allowed"):
        load_scenario(str(big))
    binary = tmp_path / "bin.yaml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ScenarioError, match="not UTF-8"):
        load_scenario(str(binary))
    with pytest.raises(ScenarioError, match="is a directory"):
        load_scenario(str(tmp_path))


def test_error_messages_never_print_a_huge_value() -> None:
    huge = ["x" * 1000] * 10_000
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict({"name": "h", "duration_s": huge})
    assert len(str(info.value)) < 200
    assert len(short_repr(huge)) < 100


# ---- the command line ----------------------------------------------------------------------


def test_scenarios_validate_refuses_an_alias_bomb_with_one_line(tmp_path: Path) -> None:
    path = tmp_path / "bomb.yaml"
    path.write_text(_bomb(9))
    started = time.perf_counter()
    proc = cli("scenarios", "--validate", str(path), timeout=60)
    assert time.perf_counter() - started < 30
    assert proc.returncode == 2
    line = one_line(proc)
    assert "bomb.yaml" in line and "YAML nodes" in line and len(line) < 300


def test_run_refuses_an_out_that_is_a_file_or_already_used(tmp_path: Path) -> None:
    a_file = tmp_path / "file"
    a_file.write_text("")
    proc = cli("run", "S2", "--out", str(a_file))
    assert proc.returncode == 2
    assert "is a file, must be a directory" in one_line(proc)
    used = tmp_path / "used"
    (used / "bag").mkdir(parents=True)
    proc = cli("run", "S2", "--out", str(used))
    assert proc.returncode == 2
    assert "already exists" in one_line(proc)


def test_run_refuses_a_contact_table_that_is_a_directory(tmp_path: Path) -> None:
    (tmp_path / "tables").mkdir()
    path = tmp_path / "s.yaml"
    path.write_text("name: t\ncontact:\n  both: [{t: 0.0, law: 'table:tables'}]\n")
    proc = cli("run", str(path), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2
    line = one_line(proc)
    assert "contact.left[0].law" in line and "is a directory" in line


@pytest.mark.skipif(os.geteuid() != 0, reason="mounting a read-only tmpfs needs root")
def test_run_into_a_read_only_file_system_is_one_line_exit_5(tmp_path: Path) -> None:
    mnt = tmp_path / "ro"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(mnt)]).returncode:
        pytest.skip("mount -t tmpfs refused on this machine")
    try:
        proc = cli("run", "S2", "--out", str(mnt / "out"), "--duration", "0.1")
    finally:
        subprocess.run(["umount", str(mnt)], check=True)
    assert proc.returncode == 5, proc.stderr
    assert "Read-only file system" in one_line(proc)


# ---- pure parts ----------------------------------------------------------------------------


def test_error_line_maps_every_class_to_a_documented_code() -> None:
    import errno

    cases = [
        (FileExistsError(errno.EEXIST, "File exists", "out"), 2),
        (IsADirectoryError(errno.EISDIR, "Is a directory", "t.csv"), 2),
        (OSError(errno.ENOSPC, "No space left on device", "bag.mcap"), 5),
        (OSError(errno.EROFS, "Read-only file system", "out"), 5),
        (MemoryError(), 6),
        (ValueError("x"), 2),
        (OverflowError("damaged length"), 2),
    ]
    for exc, code in cases:
        got, line = error_line(exc)
        assert got == code and got in EXIT_CODES and "\n" not in line, (exc, got, line)
    assert "No space left on device (free some space" in error_line(cases[2][0])[1]


def test_released_domain_leaves_no_lock_file(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(domains, "LOCK_DIR", tmp_path)
    leases = [domains.acquire_domain(hint=str(i)) for i in range(3)]
    assert len({lease.domain_id for lease in leases}) == 3
    assert len(list(tmp_path.glob("*.lock"))) == 3
    for lease in leases:
        lease.release()
    assert list(tmp_path.glob("*.lock")) == []


@pytest.mark.skipif(os.geteuid() != 0, reason="mounting a small tmpfs needs root")
def test_run_onto_a_full_disk_is_one_line_exit_5(tmp_path: Path) -> None:
    """A 300 kB tmpfs fills after a few chunks of a 2 s run: the recorder stops writing
    (no exception in its callback), the run ends with one line naming both failures."""
    mnt = tmp_path / "full"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(mnt)]).returncode:
        pytest.skip("mount -t tmpfs refused on this machine")
    try:
        proc = cli("run", "S2", "--out", str(mnt / "out"), "--duration", "2", "--no-plots")
    finally:
        subprocess.run(["umount", str(mnt)], check=True)
    assert proc.returncode == 5, proc.stderr
    line = one_line(proc)
    assert "No space left on device" in line and "recording to" in line
    assert "FATAL" not in proc.stdout + proc.stderr
