"""A fresh bag opened with Foxglove's own reader stack, as the Foxglove app opens it.

tests/foxglove/read_bag.mjs reads the MCAP file with @mcap/core (indexed reader, CRCs
checked), parses every schema with @foxglove/rosmsg ``parse(text, {ros2: true})`` and decodes
every message with @foxglove/rosmsg2-serialization. This test asserts that every schema parses,
every message of every topic decodes, and the decoded values at three positions of each topic
equal what rosbags deserialises from the same bag. The npm packages come from the pinned
tests/foxglove/package-lock.json into a cache outside the repository (keyed by the lock's
sha256); Node comes from Debian's nodejs/npm when it is missing.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import math
import os
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from readhesion_bringup.harness import InProcessGraph
from readhesion_bringup.plan import build_plan
from readhesion_bringup.scenario import ContactChange, load_scenario
from readhesion_common.topics import DIAGNOSTICS

pytestmark = pytest.mark.ros

NPM_PROJECT = Path(__file__).parent / "foxglove"
CACHE_ROOT = Path(os.environ.get("READHESION_NPM_CACHE", Path.home() / ".cache" / "readhesion-npm"))
SAMPLES = 3
_NETWORK_ERRORS = ("ENOTFOUND", "EAI_AGAIN", "ECONNREFUSED", "ECONNRESET", "ETIMEDOUT", "network")


def _ensure_node() -> None:
    """Node and npm from Debian when missing (root can apt-get here)."""
    if shutil.which("node") and shutil.which("npm"):
        return
    if shutil.which("apt-get") is None or os.geteuid() != 0:
        pytest.fail("node/npm missing and cannot be installed (needs root and apt-get)")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    apt = ["apt-get", "-y", "-q"]
    install = subprocess.run(
        [*apt, "install", "nodejs", "npm"], env=env, capture_output=True, text=True
    )
    if install.returncode != 0:
        subprocess.run([*apt, "update"], env=env, capture_output=True, text=True)
        install = subprocess.run(
            [*apt, "install", "nodejs", "npm"], env=env, capture_output=True, text=True
        )
    if install.returncode != 0 or not shutil.which("node"):
        tail = (install.stderr or install.stdout).strip().splitlines()[-1:]
        pytest.skip(f"Debian's nodejs/npm could not be installed: {' '.join(tail)}")


@pytest.fixture(scope="session")
def foxglove_reader() -> Path:
    """The reader script in an npm project whose node_modules match the pinned lock."""
    _ensure_node()
    lock = (NPM_PROJECT / "package-lock.json").read_bytes()
    target = CACHE_ROOT / hashlib.sha256(lock).hexdigest()[:16]
    target.mkdir(parents=True, exist_ok=True)
    with open(target / ".lock", "w") as guard:
        fcntl.flock(guard, fcntl.LOCK_EX)
        if not (target / "node_modules" / ".installed").exists():
            for name in ("package.json", "package-lock.json"):
                shutil.copy(NPM_PROJECT / name, target / name)
            npm = subprocess.run(
                ["npm", "ci", "--no-audit", "--no-fund", "--loglevel=error"],
                cwd=target,
                capture_output=True,
                text=True,
                timeout=600,
            )
            if npm.returncode != 0:
                text = (npm.stderr + npm.stdout).strip()
                if any(code in text for code in _NETWORK_ERRORS):
                    pytest.skip(f"npm cannot reach its registry: {text.splitlines()[-1]}")
                pytest.fail(f"npm ci failed: {text}")
            (target / "node_modules" / ".installed").touch()
        shutil.copy(NPM_PROJECT / "read_bag.mjs", target / "read_bag.mjs")
    return target / "read_bag.mjs"


# A short S2 (slip at 0.6 s) of 1.2 s: every topic of the graph, /diagnostics at 0 s and 1 s.
SHORT = replace(
    load_scenario("S2"),
    name="S2_foxglove",
    duration_s=1.2,
    driver_profile="constant",
    contact_left=(ContactChange(0.0, "group1_good"), ContactChange(0.6, "group1_poor")),
    contact_right=(ContactChange(0.0, "group1_good"), ContactChange(0.6, "group1_poor")),
)


@pytest.fixture(scope="module")
def fresh_bag(ros_domain, tmp_path_factory) -> Path:
    plan = build_plan(SHORT)
    plan.node("driver").parameters["demand.t0"] = 0.2
    bag = tmp_path_factory.mktemp("foxglove") / "bag"
    with InProcessGraph(plan, bag_dir=bag, domain_id=ros_domain.domain_id) as graph:
        result = graph.run()
    assert not result.error, result.error
    (mcap,) = bag.glob("*.mcap")
    return mcap


@pytest.fixture(scope="module")
def foxglove_view(foxglove_reader: Path, fresh_bag: Path) -> dict[str, Any]:
    node = subprocess.run(
        ["node", str(foxglove_reader), str(fresh_bag), str(SAMPLES)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert node.returncode == 0, node.stderr
    view = json.loads(node.stdout)
    assert "error" not in view, view["error"]
    return view


def test_every_schema_parses_as_ros2(foxglove_view: dict[str, Any]) -> None:
    assert foxglove_view["profile"] == "ros2"
    schemas = foxglove_view["schemas"].values()
    assert len(schemas) >= 10
    failures = {s["name"]: s["error"] for s in schemas if s["error"]}
    assert failures == {}
    assert {s["encoding"] for s in schemas} == {"ros2msg"}
    assert {"name": "rosbag2", "keys": ["serialized_metadata"]} in foxglove_view["metadata"]


def test_every_message_of_every_topic_decodes(
    foxglove_view: dict[str, Any], fresh_bag: Path
) -> None:
    from rosbags.highlevel import AnyReader

    with AnyReader([fresh_bag]) as reader:
        counts: dict[str, int] = {}
        for conn in reader.connections:
            counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
    topics = foxglove_view["topics"]
    assert DIAGNOSTICS.name in topics and "/plant/wheelset_state" in topics
    for name, topic in topics.items():
        assert topic["errors"] == [], name
        assert topic["count"] == topic["decoded"] == counts[name] > 0, name
        assert topic["encoding"] == "cdr"
        assert topic["metadata"]["topic_type_hash"].startswith("RIHS01_"), name
        assert topic["metadata"]["offered_qos_profiles"], name


def _plain(value: Any, typestore: Any) -> Any:
    """A rosbags message as the JSON the reader script prints (its declared fields only, no
    constants; numpy arrays as lists)."""
    if hasattr(value, "__msgtype__"):
        names = [name for name, _ in typestore.fielddefs[value.__msgtype__][1]]
        return {name: _plain(getattr(value, name), typestore) for name in names}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, list | tuple):
        return [_plain(v, typestore) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _from_js(value: Any) -> Any:
    if isinstance(value, dict):
        if set(value) == {"bigint"}:
            return int(value["bigint"])
        if set(value) == {"float"}:
            return float(value["float"])
        return {k: _from_js(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_from_js(v) for v in value]
    return value


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        return math.isnan(b)
    if isinstance(a, bool) or isinstance(b, bool):
        return bool(a) == bool(b) and isinstance(a, bool | int) and isinstance(b, bool | int)
    return bool(a == b)


def test_decoded_values_equal_rosbags(foxglove_view: dict[str, Any], fresh_bag: Path) -> None:
    """Exact equality: both decode the same CDR bytes into float64/int values."""
    from rosbags.highlevel import AnyReader

    wanted = {
        name: {int(i): _from_js(v) for i, v in topic["samples"].items()}
        for name, topic in foxglove_view["topics"].items()
    }
    for name, samples in wanted.items():
        assert len(samples) == min(SAMPLES, foxglove_view["topics"][name]["count"]), name
    seen: dict[str, int] = {}
    compared = 0
    with AnyReader([fresh_bag]) as reader:
        for conn, _log, raw in reader.messages():
            index = seen.get(conn.topic, 0)
            seen[conn.topic] = index + 1
            if index in wanted[conn.topic]:
                ours = _plain(reader.deserialize(raw, conn.msgtype), reader.typestore)
                assert _same(ours, wanted[conn.topic][index]), (conn.topic, index)
                compared += 1
    assert compared == sum(len(s) for s in wanted.values())
