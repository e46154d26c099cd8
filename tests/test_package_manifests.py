"""Every ROS package's package.xml declares what its Python code imports, so that
``rosdep install --from-paths ros2_ws/src`` on a normal ROS 2 install brings in everything.

The imports of each package under ros2_ws/src are read with ``ast`` (every module, imports
inside functions and ``try`` blocks included; the package's test/ folder separately). A name
of the standard library or of the package itself needs nothing; a ROS package (one the ament
index knows, or another package of the workspace) must be declared under its own name; any
other name maps to its rosdep key through ``ROSDEP_KEYS`` (keys as rosdistro's
rosdep/python.yaml spells them). A few PyPI packages have no rosdep key at all
(``NO_ROSDEP_KEY``): they must be pinned in scripts/requirements.lock instead. The check also
runs the other way: a declared key that is neither a ROS package nor imported fails it (a
stale or misspelt key makes ``rosdep install`` fail on a normal install).
"""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "ros2_ws" / "src"
LOCK = ROOT / "scripts" / "requirements.lock"

ROSDEP_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "numba": "python3-numba",
    "rosbags": "python3-rosbags-pip",
    "filterpy": "python3-filterpy-pip",
    "websockets": "python3-websockets",
    "pytest": "python3-pytest",
    "hypothesis": "python3-hypothesis",
}
"""Import name -> rosdep key of the PyPI/Debian package that provides it."""

NO_ROSDEP_KEY = {
    "mcap": "mcap",
    "lz4": "lz4",
    "backports": "backports.zstd",
    "foxglove": "foxglove-sdk",
    "dask": "dask",
    "distributed": "distributed",
    "pyarrow": "pyarrow",
    "tqdm": "tqdm",
}
"""Import name -> PyPI name, for packages rosdep has no key for (pinned in the lock)."""

TEST_RUNNER = "python3-pytest"
"""colcon test's runner of an ament_python package: declared whether or not a test imports it."""

BUILD_ONLY = {"setuptools"}
"""setup.py's own import: the build tool, declared by ament_python's build type."""


def _packages() -> list[Path]:
    return sorted(p.parent for p in SRC.glob("*/package.xml"))


def _imports(files: list[Path]) -> set[str]:
    """Top-level names imported by ``files`` (absolute imports only)."""
    names: set[str] = set()
    for path in files:
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names


def _is_ros_package(name: str, workspace: set[str]) -> bool:
    if name in workspace:
        return True
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        get_package_share_directory(name)
    except (PackageNotFoundError, ValueError):
        return False
    return True


def _required(names: set[str], own: str, workspace: set[str]) -> tuple[set[str], set[str]]:
    """(rosdep keys needed, names no rule covers) for the imported ``names``."""
    keys, unknown = set(), set()
    for name in names - {own} - BUILD_ONLY:
        if name in sys.stdlib_module_names or name in NO_ROSDEP_KEY:
            continue
        if name in ROSDEP_KEYS:
            keys.add(ROSDEP_KEYS[name])
        elif _is_ros_package(name, workspace):
            keys.add(name)
        else:
            unknown.add(name)
    return keys, unknown


def _declared(manifest: Path) -> tuple[set[str], set[str]]:
    """(run-time keys: depend + exec_depend, test_depend keys) of a package.xml."""
    root = ET.parse(manifest).getroot()
    run = {e.text.strip() for tag in ("depend", "exec_depend") for e in root.iter(tag) if e.text}
    test = {e.text.strip() for e in root.iter("test_depend") if e.text}
    return run, test


PACKAGES = _packages()
WORKSPACE = {p.name for p in PACKAGES}


def test_the_workspace_has_packages_to_check() -> None:
    assert {"readhesion_common", "readhesion_bringup", "traction_plant"} <= WORKSPACE


@pytest.mark.parametrize("package", PACKAGES, ids=lambda p: p.name)
def test_package_xml_declares_every_import(package: Path) -> None:
    files = [f for f in package.rglob("*.py") if "test" not in f.relative_to(package).parts[:1]]
    tests = sorted((package / "test").rglob("*.py")) if (package / "test").is_dir() else []
    run, test = _declared(package / "package.xml")
    needed, unknown = _required(_imports(files), package.name, WORKSPACE)
    needed_by_tests, unknown_in_tests = _required(_imports(tests), package.name, WORKSPACE)
    assert unknown | unknown_in_tests == set(), (
        f"{package.name}: imports with no rosdep rule; add them to ROSDEP_KEYS or NO_ROSDEP_KEY"
    )
    assert needed - run == set(), f"{package.name}/package.xml: add <exec_depend> for these"
    assert needed_by_tests - run - test == set(), (
        f"{package.name}/package.xml: add <test_depend> for these"
    )
    stale = {
        key
        for key in run | test
        if key not in needed | needed_by_tests | {TEST_RUNNER}
        and not _is_ros_package(key, WORKSPACE)
    }
    assert stale == set(), f"{package.name}/package.xml: declares keys nothing imports"


def test_imports_without_a_rosdep_key_are_pinned() -> None:
    pinned = {
        line.split("==")[0].strip().lower()
        for line in LOCK.read_text(encoding="utf-8").splitlines()
        if "==" in line
    }
    used = set()
    for package in PACKAGES:
        used |= _imports(list(package.rglob("*.py"))) & set(NO_ROSDEP_KEY)
    assert used, "NO_ROSDEP_KEY lists nothing the workspace imports"
    missing = {NO_ROSDEP_KEY[name] for name in used if NO_ROSDEP_KEY[name].lower() not in pinned}
    assert missing == set()
