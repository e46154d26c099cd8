"""scripts/setup.sh is safe to start twice at once and heals after a failure.

Runs the real script on a throwaway checkout (scripts/ plus one small package, so a colcon
build takes seconds) whose .venv is a symlink to this checkout's ready venv: the venv steps are
then skipped (nothing in the shared venv is written), the lock, the colcon step and its marker
are exercised for real.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
VENV = ROOT / ".venv"
PACKAGE = "readhesion_common"

pytestmark = pytest.mark.skipif(
    not (VENV / ".cmake-fixed").is_file() or shutil.which("flock") is None,
    reason="needs this checkout's ready venv and flock(1)",
)


def _checkout(tmp: Path) -> Path:
    clone = tmp / "clone"
    shutil.copytree(ROOT / "scripts", clone / "scripts", ignore=shutil.ignore_patterns("__py*"))
    shutil.copytree(
        ROOT / "ros2_ws" / "src" / PACKAGE,
        clone / "ros2_ws" / "src" / PACKAGE,
        ignore=shutil.ignore_patterns("__py*", "test"),
    )
    (clone / ".venv").symlink_to(VENV.resolve())
    return clone


def _start(clone: Path) -> subprocess.Popen[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("AMENT", "COLCON"))}
    return subprocess.Popen(
        ["bash", str(clone / "scripts" / "setup.sh")],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )


def test_two_concurrent_setups_of_a_fresh_checkout_both_succeed(tmp_path: Path) -> None:
    clone = _checkout(tmp_path)
    marker_before = (VENV / ".lock.sha256").read_text()
    first, second = _start(clone), _start(clone)
    out = [p.communicate(timeout=300)[0] for p in (first, second)]
    assert [first.returncode, second.returncode] == [0, 0], out
    both = "".join(out)
    assert both.count("colcon build in ros2_ws") == 1, both
    assert "waiting for it" in both, both
    assert (clone / "ros2_ws" / "install" / PACKAGE).is_dir()
    assert (clone / "ros2_ws" / "install" / ".build.sha256").read_text().strip()
    assert (VENV / ".lock.sha256").read_text() == marker_before


def test_failed_setup_says_why_and_the_next_run_heals(tmp_path: Path) -> None:
    clone = _checkout(tmp_path)
    setup_py = clone / "ros2_ws" / "src" / PACKAGE / "setup.py"
    good = setup_py.read_text()
    setup_py.write_text("raise SystemExit('broken on purpose')\n" + good)
    broken = _start(clone)
    out = broken.communicate(timeout=300)[0]
    assert broken.returncode == 1, out
    assert "setup: colcon build failed" in out.splitlines()[-1], out
    assert not (clone / "ros2_ws" / "install" / ".build.sha256").exists()
    setup_py.write_text(good)
    healed = _start(clone)
    out = healed.communicate(timeout=300)[0]
    assert healed.returncode == 0, out
    assert "colcon build in ros2_ws" in out
    assert (clone / "ros2_ws" / "install" / PACKAGE).is_dir()
