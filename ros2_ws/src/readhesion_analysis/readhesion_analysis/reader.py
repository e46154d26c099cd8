"""Bags read into memory: ``read_bag`` and the per-topic columns it returns (no ROS here).

``read_bag`` opens a folder or a bare ``.mcap`` with ``rosbags.highlevel.AnyReader`` and
returns, per topic, one numpy array per numeric/bool field (dotted names such as
``header.stamp.sec``), the message stamps in integer nanoseconds and seconds, strings as lists,
variable-length numeric fields as lists of arrays and sequences of messages (DiagnosticArray's
status) as lists of rosbags messages. Every failure is a one-line ``BagError``
(readhesion_recording.bag); a truncated file names what ``readhesion recover`` can salvage.
"""

from __future__ import annotations

import operator
import os
import struct
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from readhesion_common.cdr import MSG_PRIMITIVES, STRINGS, UnsupportedError, decode_columns
from readhesion_recording.bag import (
    MCAP_MAGIC,
    BagCorruptedError,
    BagError,
    BagTruncatedError,
    MissingTopicError,
    load_yaml,
)
from readhesion_recording.recovery import scan_mcap


def _mcap_files(path: Path) -> list[Path]:
    meta = path / "metadata.yaml"
    if meta.is_file():
        try:
            info = load_yaml(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
            return [path / p for p in info["relative_file_paths"]]
        except (yaml.YAMLError, KeyError, TypeError):
            raise BagCorruptedError(f"{path}: corrupted metadata.yaml") from None
    return sorted(path.glob("*.mcap"))


def _custom_data(bag: Path) -> dict[str, str]:
    try:
        text = (bag / "metadata.yaml").read_text(encoding="utf-8")
        info = load_yaml(text)["rosbag2_bagfile_information"]
        return {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError):
        return {}


def _check_file(path: Path, bag: Path) -> None:
    """One-line errors for a missing, non-MCAP or truncated file (cheap: header and tail)."""
    if not path.is_file():
        raise BagCorruptedError(f"{bag}: missing {path.name} listed in metadata.yaml")
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(8)
        if head != MCAP_MAGIC:
            raise BagError(f"{bag}: not a bag ({path.name} is not an MCAP file)")
        f.seek(max(0, size - 8))
        tail = f.read(8)
    if tail != MCAP_MAGIC or size < 8 + 37:
        scan = scan_mcap(path)
        raise BagTruncatedError(
            f"{bag}: truncated ({path.name} {scan.reason or 'has no footer'}; "
            f"{scan.messages} messages in {scan.chunks} complete chunks are salvageable with "
            f"`readhesion recover {bag}`)"
        )


# --------------------------------------------------------------------------------------------
# Reading


@dataclass
class TopicData:
    """Every message of one topic, one array per numeric/bool field (dotted names)."""

    name: str
    type: str
    stamp_ns: np.ndarray  # int64, the message's own stamp (header.stamp or clock), else log time
    log_time_ns: np.ndarray  # int64
    fields: dict[str, np.ndarray] = field(default_factory=dict)
    strings: dict[str, list[Any]] = field(default_factory=dict)  # str, or list[str] per message
    sequences: dict[str, list[np.ndarray]] = field(default_factory=dict)
    nested: dict[str, list[list[Any]]] = field(default_factory=dict)
    """Sequences of messages (DiagnosticArray.status): rosbags message objects per message."""

    @property
    def stamp_s(self) -> np.ndarray:
        """Stamps in seconds (float64; exact to about 0.1 ns over a day)."""
        return self.stamp_ns / 1e9

    def __len__(self) -> int:
        return len(self.log_time_ns)

    def __getitem__(self, name: str) -> Any:
        for table in (self.fields, self.strings, self.sequences, self.nested):
            if name in table:
                return table[name]
        raise KeyError(f"{self.name}: no field {name!r} (have {', '.join(self.fields)})")


@dataclass
class RecordedRun:
    """A bag read into memory."""

    path: Path
    topics: dict[str, TopicData]
    custom_data: dict[str, str] = field(default_factory=dict)

    def __getitem__(self, topic: str) -> TopicData:
        if topic not in self.topics:
            raise MissingTopicError(f"{self.path}: missing topic {topic}")
        return self.topics[topic]

    def __contains__(self, topic: object) -> bool:
        return topic in self.topics

    def counts(self) -> dict[str, int]:
        """Messages per topic."""
        return {name: len(t) for name, t in self.topics.items()}

    def require(self, topics: Iterable[str]) -> None:
        """MissingTopicError naming the first expected topic that is absent or empty."""
        for topic in topics:
            if topic not in self.topics:
                raise MissingTopicError(f"{self.path}: missing topic {topic}")
            if len(self.topics[topic]) == 0:
                raise MissingTopicError(f"{self.path}: topic {topic} has no messages")


@dataclass
class _Column:
    name: str
    kind: str  # numeric | string | sequence | strings | messages
    getter: Callable[[Any], Any]
    dtype: Any = None
    values: list[Any] = field(default_factory=list)


def _plan(typestore: Any, type_name: str, prefix: str = "") -> list[_Column]:
    """Columns of a message type, flattened depth first (a sequence of messages is one column
    of message lists)."""
    _, fields = typestore.fielddefs[type_name]
    columns: list[_Column] = []
    for name, (nodetype, detail) in fields:
        dotted = f"{prefix}{name}"
        kind = int(nodetype)
        if kind == 1:  # BASE
            base = detail[0]
            if base in STRINGS:
                columns.append(_Column(dotted, "string", operator.attrgetter(dotted)))
            elif base in MSG_PRIMITIVES:
                dtype = MSG_PRIMITIVES[base].dtype
                columns.append(_Column(dotted, "numeric", operator.attrgetter(dotted), dtype))
        elif kind == 2:  # NAME
            columns.extend(_plan(typestore, detail, f"{dotted}."))
        elif kind in (3, 4):  # ARRAY, SEQUENCE
            (sub_kind, sub_detail), _count = detail
            if int(sub_kind) == 1 and sub_detail[0] in MSG_PRIMITIVES:
                dtype = MSG_PRIMITIVES[sub_detail[0]].dtype
                columns.append(_Column(dotted, "sequence", operator.attrgetter(dotted), dtype))
            elif int(sub_kind) == 1 and sub_detail[0] in STRINGS:
                columns.append(_Column(dotted, "strings", operator.attrgetter(dotted)))
            elif int(sub_kind) == 2:  # NAME: a sequence of messages
                columns.append(_Column(dotted, "messages", operator.attrgetter(dotted)))
    return columns


def _decode_topic(typestore: Any, type_name: str, raws: Sequence[bytes]) -> list[_Column]:
    """All messages of one topic as columns: vectorised when the type allows, else through
    rosbags' per-message deserializer (sequences of messages need that path)."""
    columns = _plan(typestore, type_name)
    try:
        decoded = decode_columns(typestore.fielddefs, type_name, raws)
    except UnsupportedError:
        deserialize = typestore.deserialize_cdr
        for raw in raws:
            msg = deserialize(raw, type_name)
            for col in columns:
                col.values.append(col.getter(msg))
        return columns
    for col in columns:
        col.values = decoded[col.name][1]
    return columns


_STAMP_FIELDS = (("header.stamp.sec", "header.stamp.nanosec"), ("clock.sec", "clock.nanosec"))


def read_bag(
    path: str | os.PathLike[str],
    topics: Iterable[str] | None = None,
    expected_topics: Iterable[str] = (),
) -> RecordedRun:
    """Read a bag folder or bare .mcap into a ``RecordedRun`` (one-line ``BagError`` on failure).

    ``topics`` limits what is deserialised; ``expected_topics`` must be present and non-empty.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag2 import ReaderError
    from rosbags.serde import SerdeError

    bag = Path(path)
    if not bag.exists():
        raise BagError(f"{bag}: no such file or directory")
    if bag.is_dir():
        files = _mcap_files(bag)
        if not files:
            raise BagError(f"{bag}: not a bag (no metadata.yaml and no .mcap file)")
        open_path = bag if (bag / "metadata.yaml").is_file() else files[0]
        if not (bag / "metadata.yaml").is_file() and len(files) > 1:
            raise BagError(f"{bag}: not a bag (no metadata.yaml and {len(files)} .mcap files)")
    else:
        files = [bag]
        open_path = bag
    for f in files:
        _check_file(f, bag)
    wanted = None if topics is None else set(topics)
    custom = _custom_data(bag) if bag.is_dir() else {}
    out: dict[str, TopicData] = {}
    try:
        with AnyReader([open_path]) as reader:
            per_topic: dict[str, tuple[str, list[int], list[bytes]]] = {}
            plans: dict[int, tuple[str, list[int], list[bytes]]] = {}
            for conn in reader.connections:
                if wanted is not None and conn.topic not in wanted:
                    continue
                if conn.topic not in per_topic:
                    per_topic[conn.topic] = (conn.msgtype, [], [])
                plans[conn.id] = per_topic[conn.topic]
            conns = [c for c in reader.connections if c.id in plans]
            for conn, log_time, raw in reader.messages(connections=conns) if conns else ():
                _, logs, raws = plans[conn.id]
                logs.append(log_time)
                raws.append(raw)
            for topic, (msgtype, logs, raws) in per_topic.items():
                columns = _decode_topic(reader.typestore, msgtype, raws)
                raws.clear()
                names = {c.name for c in columns}
                stamp_cols = next(
                    (pair for pair in _STAMP_FIELDS if pair[0] in names and pair[1] in names),
                    None,
                )
                out[topic] = _topic_data(topic, msgtype, logs, columns, stamp_cols)
    except (
        AnyReaderError,
        ReaderError,
        SerdeError,
        KeyError,
        struct.error,
        UnicodeDecodeError,
    ) as exc:
        text = " ".join(str(a) for a in getattr(exc, "args", ())) or type(exc).__name__
        raise BagCorruptedError(f"{bag}: corrupted ({text})") from None
    except ValueError as exc:
        if isinstance(exc, BagError):
            raise
        raise BagCorruptedError(f"{bag}: corrupted ({exc})") from None
    run = RecordedRun(bag, out, custom)
    run.require(expected_topics)
    return run


def _topic_data(
    topic: str,
    msgtype: str,
    logs: list[int],
    columns: list[_Column],
    stamp_cols: tuple[str, str] | None,
) -> TopicData:
    log_ns = np.asarray(logs, dtype=np.int64)
    data = TopicData(topic, msgtype, log_ns, log_ns)
    for col in columns:
        if col.kind == "numeric":
            data.fields[col.name] = np.asarray(col.values, dtype=col.dtype).reshape(-1)
        elif col.kind == "string":
            data.strings[col.name] = list(col.values)
        elif col.kind == "sequence":
            data.sequences[col.name] = [np.asarray(v, dtype=col.dtype) for v in col.values]
        elif col.kind == "messages":
            data.nested[col.name] = [list(v) for v in col.values]
        else:
            data.strings[col.name] = [list(v) for v in col.values]
        col.values = []
    if stamp_cols is not None:
        sec = data.fields[stamp_cols[0]].astype(np.int64)
        nsec = data.fields[stamp_cols[1]].astype(np.int64)
        data.stamp_ns = sec * 1_000_000_000 + nsec
    return data
