"""The Foxglove layout of a run (share/foxglove/run_overview.json): the installed file is what
readhesion_bringup.foxglove_layout builds, and every message path it plots names a topic of
the graph and a field of that topic's message type (or of the layout's own user script)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from readhesion_bringup.foxglove_layout import (
    PLOTS,
    SPEEDS_SCRIPT,
    SPEEDS_TOPIC,
    STATES,
    overview_json,
)
from readhesion_common.cdr import message_class
from readhesion_common.topics import BY_NAME, WHEELSET_STATE

SOURCE = Path(__file__).resolve().parents[1] / (
    "ros2_ws/src/readhesion_bringup/share/foxglove/run_overview.json"
)


def test_the_file_is_the_generated_layout() -> None:
    assert SOURCE.read_text(encoding="utf-8") == overview_json()


@pytest.mark.ros
def test_the_layout_is_installed() -> None:
    from ament_index_python.packages import get_package_share_directory

    installed = Path(get_package_share_directory("readhesion_bringup"), "foxglove", SOURCE.name)
    assert installed.read_text(encoding="utf-8") == SOURCE.read_text(encoding="utf-8")


def _paths(node: object) -> list[str]:
    if isinstance(node, dict):
        found = [node["value"]] if isinstance(node.get("value"), str) else []
        return found + [p for v in node.values() for p in _paths(v)]
    if isinstance(node, list):
        return [p for v in node for p in _paths(v)]
    return []


def test_every_message_path_names_a_topic_and_a_field() -> None:
    layout = json.loads(SOURCE.read_text(encoding="utf-8"))
    paths = _paths(layout["content"])
    expected = [p for _, series in PLOTS for p, _ in series] + [p for p, _ in STATES]
    assert sorted(paths) == sorted(expected)
    script_fields = set(re.findall(r"^\s+(\w+): m\.", SPEEDS_SCRIPT, re.MULTILINE))
    assert script_fields == {"vehicle", "left_wheel", "right_wheel"}
    for path in paths:
        topic, _, fld = path.rpartition(".")
        if topic == SPEEDS_TOPIC:
            assert fld in script_fields, path
            continue
        assert topic in BY_NAME, path
        fields = message_class(BY_NAME[topic].type)().get_fields_and_field_types()
        assert fld in fields, path


def test_the_user_script_reads_fields_of_wheelset_state() -> None:
    fields = message_class(WHEELSET_STATE.type)().get_fields_and_field_types()
    used = set(re.findall(r"m\.(\w+)", SPEEDS_SCRIPT))
    assert used and used <= set(fields)
    layout = json.loads(SOURCE.read_text(encoding="utf-8"))
    assert [s["sourceCode"] for s in layout["userScripts"].values()] == [SPEEDS_SCRIPT]
