"""Bags on disk: a lean rosbag2/MCAP writer and the schema and metadata it stores (no ROS here).

``BagWriter`` writes a rosbag2 bag folder ``DIR/`` = ``metadata.yaml`` + ``DIR_0.mcap``
in the layout rosbag2's MCAP storage plugin writes (profile ``ros2``, ``ros2msg`` schemas named
``pkg/msg/Type`` carrying every dependency as ``MSG: pkg/Type``, ``cdr`` messages, channel
metadata ``offered_qos_profiles`` and ``topic_type_hash``, a ``rosbag2`` Metadata record, chunk
indexes and a Statistics record). It is a writer of its own rather than rosbags' or mcap's
because both cost about 8 us of CPU per message here (docs/recording.md), the whole per-message
budget of the recorder, and neither lets the caller bound the data lost on a crash by closing
chunks on a time limit. This one appends each message to an in-memory chunk (1.5 us),
and closes the chunk when it exceeds ``chunk_bytes`` or spans ``chunk_period_ns`` of log time,
writing it and its message indexes in one go and flushing the file. Schemas and channels are
written outside chunks, before the first message that uses them, so a file cut anywhere keeps
every complete chunk readable by ``readhesion_recording.recovery``.

The errors (``BagError`` and its kinds) are shared with the reader (readhesion_analysis.reader).
"""

from __future__ import annotations

import itertools
import json
import os
import re
import struct
import zlib
from array import array
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import yaml

from readhesion_common.cdr import MSG_PRIMITIVES, STRINGS

MCAP_MAGIC = b"\x89MCAP0\r\n"
DELIMITER = "=" * 80
ROS_DISTRO = "kilted"
ROSBAG2_VERSION = 9

CUSTOM_DATA_RECORD = "custom_data"
DEFAULT_CHUNK_BYTES = 1 << 20
"""Close a chunk once it holds 1 MiB: about 0.9 s of the full graph (about 1.2 kB per step)."""
DEFAULT_CHUNK_PERIOD_NS = 100_000_000
"""Close a chunk once it spans 100 ms of log (sim) time: a crash loses at most that much."""

_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_CHUNK_INDEX, _OP_STATISTICS = 0x06, 0x07, 0x08, 0x0B
_OP_METADATA, _OP_METADATA_INDEX, _OP_SUMMARY_OFFSET, _OP_DATA_END = 0x0C, 0x0D, 0x0E, 0x0F

_pack_message = struct.Struct("<BQHIQQ").pack  # opcode, length, channel, sequence, log, publish
_RECORD_HEADER = struct.Struct("<BQ")
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_STAMP_LE, _STAMP_BE = struct.Struct("<iI"), struct.Struct(">iI")


_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_YAML_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def dump_yaml(data: Any, **kwargs: Any) -> str:
    """YAML text of ``data`` (the C dumper when PyYAML has it)."""
    return str(yaml.dump(data, Dumper=_YAML_DUMPER, **kwargs))


def load_yaml(text: str) -> Any:
    """Safe-load YAML text (the C loader when PyYAML has it)."""
    return yaml.load(text, Loader=_YAML_LOADER)


class BagError(ValueError):
    """A bag that cannot be read as asked; the message is one line naming the bag."""


class BagTruncatedError(BagError):
    """The MCAP file ends without its footer (the recorder died before closing it)."""


class BagCorruptedError(BagError):
    """The bytes of the bag are not a valid recording (bad magic, checksum, record)."""


class MissingTopicError(BagError):
    """An expected topic is absent from the bag or has no message."""


# --------------------------------------------------------------------------------------------
# Message definitions from the installed share directories


def _share_msg_file(type_name: str) -> Path:
    pkg, kind, name = _split_type(type_name)
    from ament_index_python.packages import (
        PackageNotFoundError,
        get_package_share_directory,
    )

    try:
        share = Path(get_package_share_directory(pkg))
    except PackageNotFoundError:
        raise BagError(f"message type {type_name}: package {pkg} is not installed") from None
    path = share / kind / f"{name}.msg"
    if not path.is_file():
        raise BagError(f"message type {type_name}: no definition at {path}")
    return path


def _split_type(type_name: str) -> tuple[str, str, str]:
    parts = type_name.split("/")
    if len(parts) == 2:
        return parts[0], "msg", parts[1]
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[1], parts[2]
    raise BagError(f"message type {type_name!r}: expected pkg/msg/Type")


_MSG_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
"""A field's type in a .msg text, as rosbag2's message definition source matches it."""


def _dependencies(text: str, pkg: str) -> list[str]:
    """Non-primitive field types of a .msg text as written (``pkg/Type``; a bare ``Type`` is
    of the same package), sorted and each once, as rosbag2 collects them."""
    found = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        base = match.group(1)
        if base in MSG_PRIMITIVES or base in STRINGS:
            continue
        found.add(base if "/" in base else f"{pkg}/{base}")
    return sorted(found)


def message_definition(type_name: str) -> str:
    """The ros2msg schema text of ``type_name`` exactly as rosbag2's MCAP storage writes it:
    the .msg file, then each dependency not yet given (depth first, sorted by name) after a
    newline, a line of 80 '=' and ``MSG: pkg/Type`` (the name as the field spells it, which is
    what Foxglove's and rosbags' parsers look the nested type up by)."""
    pkg, _, name = _split_type(type_name)
    seen: set[str] = set()

    def text_of(full: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f"message type {type_name}: dependencies nest too deep")
        text = _share_msg_file(full).read_text(encoding="utf-8")
        out = [text]
        for dep in _dependencies(text, full.split("/")[0]):
            if dep not in seen:
                seen.add(dep)
                out.append(f"\n{DELIMITER}\nMSG: {dep}\n{text_of(dep, depth - 1)}")
        return "".join(out)

    return text_of(f"{pkg}/msg/{name}", 50)


def type_hash(type_name: str) -> str:
    """The RIHS01 type hash the message generator stored next to the .msg (``Type.json``)."""
    path = _share_msg_file(type_name).with_suffix(".json")
    try:
        hashes = json.loads(path.read_text(encoding="utf-8"))["type_hashes"]
    except (OSError, ValueError, KeyError):
        return ""
    pkg, _, name = _split_type(type_name)
    for item in hashes:
        if item.get("type_name") == f"{pkg}/msg/{name}":
            return str(item.get("hash_string", ""))
    return ""


# --------------------------------------------------------------------------------------------
# Writing


def _string(text: str) -> bytes:
    data = text.encode("utf-8")
    return _U32.pack(len(data)) + data


def _string_map(items: Mapping[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in items.items())
    return _U32.pack(len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return _RECORD_HEADER.pack(opcode, len(body)) + body


def stamp_ns(data: bytes | memoryview) -> int:
    """Log time of a CDR-serialised message of ours: its leading builtin_interfaces/Time
    (Clock.clock or header.stamp), int32 sec + uint32 nanosec after the 4-byte encapsulation
    header, in nanoseconds; 0 for a negative time (MCAP times are unsigned)."""
    sec, nsec = (_STAMP_LE if data[1] & 1 else _STAMP_BE).unpack_from(data, 4)
    t = sec * 1_000_000_000 + nsec
    return t if t > 0 else 0


@dataclass
class ChannelInfo:
    """A topic of the bag as written."""

    id: int
    topic: str
    type: str
    offered_qos_profiles: list[dict[str, Any]]
    type_description_hash: str
    schema_id: int
    count: int = 0


def offered_qos_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    """The YAML text rosbag2 (metadata version 9) stores in a channel's offered_qos_profiles."""
    return dump_yaml(list(profiles), default_flow_style=False, sort_keys=False).strip()


class BagWriter:
    """A rosbag2 bag folder written through one MCAP file (see the module docstring).

    ``write`` is the hot path: no allocation beyond the chunk buffer and the message index.
    Not thread-safe by itself; the recorder serialises calls.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        chunk_bytes: int = DEFAULT_CHUNK_BYTES,
        chunk_period_ns: int = DEFAULT_CHUNK_PERIOD_NS,
        custom_data: Mapping[str, str] | None = None,
        library: str = "readhesion_recording.bag",
    ) -> None:
        if chunk_bytes < 1024:
            raise ValueError(f"chunk_bytes = {chunk_bytes}: must be >= 1024")
        if chunk_period_ns <= 0:
            raise ValueError(f"chunk_period_ns = {chunk_period_ns}: must be > 0")
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f"{self.path}: exists already, not overwriting")
        self.path.mkdir(parents=True)
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        self.chunk_bytes = int(chunk_bytes)
        self.chunk_period_ns = int(chunk_period_ns)
        self.custom_data = dict(custom_data or {})
        self._file: BinaryIO = open(self.mcap_path, "xb")  # noqa: SIM115 - closed by close()
        self._file.write(MCAP_MAGIC + _record(_OP_HEADER, _string("ros2") + _string(library)))
        # custom_data goes into the file at once (Metadata record "custom_data"), so a bag
        # whose recorder was killed before writing metadata.yaml keeps it through recovery.
        self._metadata_index: list[bytes] = []
        if self.custom_data:
            self._write_metadata(CUSTOM_DATA_RECORD, self.custom_data)
        self._file.flush()
        self.channels: list[ChannelInfo] = []
        self._by_topic: dict[str, ChannelInfo] = {}
        self._schemas: dict[str, tuple[int, str]] = {}  # type -> (id, definition)
        self._chunk_indexes: list[bytes] = []
        self._buf = bytearray()
        self._index: dict[int, array[int]] = {}
        """Message index of the open chunk: channel -> flat (log time, offset) pairs."""
        self._unsorted: set[int] = set()
        """Channels of the open chunk whose log times did not arrive in order."""
        self._counts: list[int] = [0]
        self._chunk_first = 0
        self._chunk_limit = self.chunk_bytes
        self._min = 2**64 - 1
        self._max = 0
        self.closed = False

    # -- set-up ----------------------------------------------------------------------------
    def add_channel(
        self,
        topic: str,
        type_name: str,
        *,
        offered_qos_profiles: Sequence[Mapping[str, Any]] = (),
        msgdef: str | None = None,
        type_description_hash: str | None = None,
    ) -> int:
        """Register a topic (and its schema on first use); returns the channel id for write()."""
        if self.closed:
            raise BagError(f"{self.path}: add_channel after close")
        if topic in self._by_topic:
            raise ValueError(f"topic = {topic}: already has channel {self._by_topic[topic].id}")
        pkg, _, name = _split_type(type_name)
        type_name = f"{pkg}/msg/{name}"
        out = bytearray()
        if type_name not in self._schemas:
            text = msgdef if msgdef is not None else message_definition(type_name)
            schema_id = len(self._schemas) + 1
            self._schemas[type_name] = (schema_id, text)
            out += self._schema_record(schema_id, type_name, text)
        schema_id = self._schemas[type_name][0]
        digest = type_hash(type_name) if type_description_hash is None else type_description_hash
        info = ChannelInfo(
            len(self.channels) + 1,
            topic,
            type_name,
            [dict(p) for p in offered_qos_profiles],
            digest,
            schema_id,
        )
        self.channels.append(info)
        self._by_topic[topic] = info
        self._counts.append(0)
        out += self._channel_record(info)
        self._file.write(out)
        self._file.flush()
        return info.id

    def channel_id(self, topic: str) -> int | None:
        """The channel of ``topic``, if registered."""
        info = self._by_topic.get(topic)
        return None if info is None else info.id

    @staticmethod
    def _schema_record(schema_id: int, type_name: str, text: str) -> bytes:
        data = text.encode("utf-8")
        body = _U16.pack(schema_id) + _string(type_name) + _string("ros2msg")
        return _record(_OP_SCHEMA, body + _U32.pack(len(data)) + data)

    @staticmethod
    def _channel_record(info: ChannelInfo) -> bytes:
        metadata = {
            "offered_qos_profiles": offered_qos_yaml(info.offered_qos_profiles),
            "topic_type_hash": info.type_description_hash,
        }
        body = _U16.pack(info.id) + _U16.pack(info.schema_id) + _string(info.topic)
        return _record(_OP_CHANNEL, body + _string("cdr") + _string_map(metadata))

    # -- hot path --------------------------------------------------------------------------
    def write(
        self,
        channel_id: int,
        log_time_ns: int,
        data: bytes | bytearray | memoryview,
        publish_time_ns: int | None = None,
    ) -> None:
        """Append one serialised message to the current chunk and its channel's index."""
        buf = self._buf
        offset = len(buf)
        if not offset:
            self._chunk_first = log_time_ns
        index = self._index.get(channel_id)
        if index is None:
            index = self._index[channel_id] = array("Q")
        elif log_time_ns < index[-2]:  # the channel's previous log time
            self._unsorted.add(channel_id)
        index.append(log_time_ns)
        index.append(offset)
        counts = self._counts
        seq = counts[channel_id] = counts[channel_id] + 1
        buf += _pack_message(
            _OP_MESSAGE,
            22 + len(data),
            channel_id,
            seq & 0xFFFFFFFF,
            log_time_ns,
            log_time_ns if publish_time_ns is None else publish_time_ns,
        )
        buf += data
        if offset >= self._chunk_limit or log_time_ns - self._chunk_first >= self.chunk_period_ns:
            self.flush_chunk()

    def write_stamped(self, channel_id: int, data: bytes, publish_time_ns: int) -> None:
        """write() with the log time read from the message's own leading stamp."""
        self.write(channel_id, stamp_ns(data), data, publish_time_ns)

    # -- chunks ----------------------------------------------------------------------------
    @property
    def chunk_count(self) -> int:
        """Chunks written so far."""
        return len(self._chunk_indexes)

    @property
    def message_count(self) -> int:
        """Messages written so far, all channels."""
        return sum(self._counts)

    def count(self, channel_id: int) -> int:
        """Messages written on a channel."""
        return self._counts[channel_id]

    def buffered_bytes(self) -> int:
        """Bytes of the open chunk (lost if the process dies now)."""
        return len(self._buf)

    def flush_chunk(self) -> None:
        """Write the open chunk, its message indexes, and flush the file to the OS. The
        indexes were built message by message, so this is a CRC and one write (a channel
        whose times came out of order is sorted here): a real-time step can afford it."""
        buf = self._buf
        if not buf:
            return
        for cid in self._unsorted:
            pairs = self._index[cid]
            ordered = sorted(zip(pairs[::2], pairs[1::2], strict=True))
            self._index[cid] = array("Q", itertools.chain.from_iterable(ordered))
        chunk_min = min(pairs[0] for pairs in self._index.values())
        chunk_max = max(pairs[-2] for pairs in self._index.values())
        start = self._file.tell()
        body = (
            _U64.pack(chunk_min)
            + _U64.pack(chunk_max)
            + _U64.pack(len(buf))
            + _U32.pack(zlib.crc32(buf))
            + _string("")
            + _U64.pack(len(buf))
        )
        out = bytearray(_RECORD_HEADER.pack(_OP_CHUNK, len(body) + len(buf)))
        out += body
        out += buf
        chunk_length = len(out)
        index_offsets = bytearray()
        for cid in sorted(self._index):
            records = self._index[cid].tobytes()
            index_offsets += struct.pack("<HQ", cid, start + len(out))
            out += _RECORD_HEADER.pack(_OP_MESSAGE_INDEX, 6 + len(records))
            out += _U16.pack(cid) + _U32.pack(len(records)) + records
        index_length = len(out) - chunk_length
        self._file.write(out)
        self._file.flush()
        self._chunk_indexes.append(
            _record(
                _OP_CHUNK_INDEX,
                _U64.pack(chunk_min)
                + _U64.pack(chunk_max)
                + _U64.pack(start)
                + _U64.pack(chunk_length)
                + _U32.pack(len(index_offsets))
                + bytes(index_offsets)
                + _U64.pack(index_length)
                + _string("")
                + _U64.pack(len(buf))
                + _U64.pack(len(buf)),
            )
        )
        self._min = min(self._min, chunk_min)
        self._max = max(self._max, chunk_max)
        self._buf = bytearray()
        self._index = {}
        self._unsorted = set()

    # -- closing ---------------------------------------------------------------------------
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return {c.topic: self._counts[c.id] for c in self.channels}

    def metadata(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping of metadata.yaml (version 9)."""
        total = sum(self._counts)
        start = self._min if total else 0
        duration = max(0, self._max - self._min) if total else 0
        return {
            "version": ROSBAG2_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": c.topic,
                        "type": c.type,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": c.offered_qos_profiles,
                        "type_description_hash": c.type_description_hash,
                    },
                    "message_count": self._counts[c.id],
                }
                for c in self.channels
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.mcap_path.name],
            "files": [
                {
                    "path": self.mcap_path.name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": total,
                }
            ],
            "custom_data": dict(self.custom_data),
            "ros_distro": ROS_DISTRO,
        }

    def _write_metadata(self, name: str, items: Mapping[str, str]) -> None:
        start = self._file.tell()
        self._file.write(_record(_OP_METADATA, _string(name) + _string_map(items)))
        length = self._file.tell() - start
        self._metadata_index.append(
            _record(_OP_METADATA_INDEX, _U64.pack(start) + _U64.pack(length) + _string(name))
        )

    def close(self) -> None:
        """Flush the last chunk, write the summary section, footer and metadata.yaml."""
        if self.closed:
            return
        self.flush_chunk()
        self.closed = True
        f = self._file
        info = self.metadata()
        text = dump_yaml(info, default_flow_style=False, sort_keys=False)
        self._write_metadata("rosbag2", {"serialized_metadata": text})
        f.write(_record(_OP_DATA_END, _U32.pack(0)))

        summary = bytearray()
        groups: list[tuple[int, int, int]] = []

        def group(opcode: int, records: Iterable[bytes]) -> None:
            begin = len(summary)
            for rec in records:
                summary.extend(rec)
            if len(summary) > begin:
                groups.append((opcode, begin, len(summary) - begin))

        group(
            _OP_SCHEMA,
            (self._schema_record(sid, t, d) for t, (sid, d) in self._schemas.items()),
        )
        group(_OP_CHANNEL, (self._channel_record(c) for c in self.channels))
        group(_OP_CHUNK_INDEX, self._chunk_indexes)
        group(_OP_METADATA_INDEX, self._metadata_index)
        total = sum(self._counts)
        stats = struct.pack(
            "<QHIIIIQQ",
            total,
            len(self._schemas),
            len(self.channels),
            0,
            len(self._metadata_index),
            len(self._chunk_indexes),
            self._min if total else 0,
            self._max if total else 0,
        )
        counts = b"".join(struct.pack("<HQ", c.id, self._counts[c.id]) for c in self.channels)
        group(_OP_STATISTICS, [_record(_OP_STATISTICS, stats + _U32.pack(len(counts)) + counts)])

        summary_start = f.tell()
        offsets_start = summary_start + len(summary)
        for opcode, begin, length in groups:
            summary.extend(
                _record(
                    _OP_SUMMARY_OFFSET,
                    struct.pack("<BQQ", opcode, summary_start + begin, length),
                )
            )
        footer_head = _RECORD_HEADER.pack(_OP_FOOTER, 20) + struct.pack(
            "<QQ", summary_start, offsets_start
        )
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        f.write(bytes(summary) + footer_head + _U32.pack(crc) + MCAP_MAGIC)
        f.flush()
        os.fsync(f.fileno())
        f.close()
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(
            dump_yaml(
                {"rosbag2_bagfile_information": info}, default_flow_style=False, sort_keys=False
            ),
            encoding="utf-8",
        )
        tmp.replace(self.path / "metadata.yaml")

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
