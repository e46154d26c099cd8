"""Truncated bags: what a killed recorder left readable, and a complete bag rewritten from it.

A bag whose recorder died (kill -9, power cut) has an MCAP file without summary or footer and no
metadata.yaml; every chunk the writer flushed before (readhesion_recording.bag) is complete and
checksummed. ``scan_mcap`` reads such a file front to back with ``mcap``'s StreamReader
(chunks checked against their CRC, a damaged one skipped), stopping at the first cut-off record;
``recover_bag`` writes a complete bag from what it read.
"""

from __future__ import annotations

import operator
import os
import shutil
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from readhesion_recording.bag import (
    CUSTOM_DATA_RECORD,
    MCAP_MAGIC,
    BagError,
    BagWriter,
    dump_yaml,
    load_yaml,
)

_RECORD_HEADER_SIZE = 9


@dataclass
class ScanResult:
    """What a sequential pass over an MCAP file found."""

    path: Path
    complete: bool  # ends with footer + magic
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    chunks: int = 0
    bad_chunks: int = 0
    messages: int = 0
    reason: str = ""  # why the scan stopped before the end, if it did
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)  # Metadata records


def _cut_reason(f: Any, end: int, size: int) -> str:
    """Why the records stop at byte ``end`` of a ``size``-byte file."""
    if end >= size:
        return "ends without footer"
    if size - end < _RECORD_HEADER_SIZE:
        return "ends inside a record header"
    f.seek(end)
    return f"record 0x{f.read(1)[0]:02x} at offset {end} is cut off"


def _iter_mcap_messages(path: Path, result: ScanResult) -> Iterator[Message]:
    """Every message of a complete record, in file order, filling ``result``; stops quietly at
    the first incomplete record."""
    size = path.stat().st_size
    with open(path, "rb") as f:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            result.reason = "no MCAP magic"
            return
        records = StreamReader(f, skip_magic=True, emit_chunks=True).records
        end = len(MCAP_MAGIC)
        footer = False
        while True:
            try:
                record = next(records)
            except StopIteration:
                result.complete = footer
                return
            except (McapError, struct.error):
                if footer:
                    result.reason = "footer without closing magic"
                else:
                    result.reason = _cut_reason(f, end, size)
                return
            end = f.tell()
            if isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except (McapError, ValueError, struct.error):
                    result.bad_chunks += 1
                    continue
                result.chunks += 1
                for item in inner:
                    if isinstance(item, Message):
                        result.messages += 1
                        yield item
                    else:
                        _keep(item, result)
            elif isinstance(record, Message):
                result.messages += 1
                yield record
            elif isinstance(record, Footer):
                footer = True
            else:
                _keep(record, result)


def _keep(record: Any, result: ScanResult) -> None:
    """Schemas, channels (first of each id) and Metadata records of a scan."""
    if isinstance(record, Schema):
        result.schemas.setdefault(record.id, record)
    elif isinstance(record, Channel):
        result.channels.setdefault(record.id, record)
    elif isinstance(record, Metadata):
        result.metadata[record.name] = dict(record.metadata)


def iter_mcap_messages(path: Path, result: ScanResult) -> Iterator[Message]:
    """Every message of a chunk whose CRC checks out, in file order, filling ``result``
    (damaged chunks are skipped and counted in ``result.bad_chunks``)."""
    return _iter_mcap_messages(path, result)


def scan_mcap(path: str | os.PathLike[str]) -> ScanResult:
    """One sequential pass over ``path``: is it complete, and what is readable."""
    result = ScanResult(Path(path), complete=False)
    for _ in _iter_mcap_messages(result.path, result):
        pass
    return result


# --------------------------------------------------------------------------------------------
# Recovery


@dataclass
class RecoveryReport:
    """What ``recover_bag`` salvaged."""

    bag: Path
    already_complete: bool
    counts: dict[str, int]
    chunks: int
    bad_chunks: int
    reason: str
    kept_original: Path | None
    output: Path | None = None  # where the complete bag now is


def recover_bag(
    path: str | os.PathLike[str], output: str | os.PathLike[str] | None = None
) -> RecoveryReport:
    """Rewrite a complete bag (MCAP with summary + metadata.yaml) from what is readable.

    ``path`` is a bag folder or a bare .mcap. Without ``output`` a folder is repaired in place:
    the damaged file is kept as ``NAME.mcap.truncated`` and a complete ``NAME.mcap`` and
    metadata.yaml take its place. A bare file needs ``output`` (a new folder) or gets
    ``STEM_recovered/``. A complete bag is left alone (``already_complete``).
    """
    src = Path(path)
    if not src.exists():
        raise BagError(f"{src}: no such bag")
    if src.is_dir():
        files = sorted(src.glob("*.mcap"))
        if len(files) != 1:
            raise BagError(f"{src}: not a bag (expected one .mcap file, found {len(files)})")
        mcap = files[0]
    else:
        mcap = src
    scan = ScanResult(mcap, complete=False)
    messages = [
        (m.channel_id, m.log_time, m.publish_time, m.data) for m in _iter_mcap_messages(mcap, scan)
    ]
    if scan.reason == "no MCAP magic":
        raise BagError(f"{src}: not a bag ({mcap.name} is not an MCAP file)")
    if (
        scan.complete
        and scan.bad_chunks == 0
        and output is None
        and (src / "metadata.yaml").exists()
    ):
        counts: dict[str, int] = {}
        for cid, *_ in messages:
            topic = scan.channels[cid].topic if cid in scan.channels else f"channel {cid}"
            counts[topic] = counts.get(topic, 0) + 1
        return RecoveryReport(src, True, counts, scan.chunks, 0, "", None, src)
    if not messages:
        why = scan.reason or f"{scan.bad_chunks} damaged chunk(s)"
        raise BagError(f"{src}: nothing readable to salvage ({why}); the bag is left as it was")

    if output is not None:
        dest = Path(output)
    elif src.is_dir():
        dest = src.parent / f".{src.name}.recovering"
        if dest.exists():
            shutil.rmtree(dest)
    else:
        dest = src.with_name(f"{src.stem}_recovered")
    custom: dict[str, str] = dict(scan.metadata.get(CUSTOM_DATA_RECORD, {}))
    old_meta = src / "metadata.yaml" if src.is_dir() else None
    if old_meta is not None and old_meta.is_file():
        try:
            old = load_yaml(old_meta.read_text(encoding="utf-8"))
            custom.update(old["rosbag2_bagfile_information"].get("custom_data") or {})
            custom.pop("recovered_from", None)
        except (yaml.YAMLError, KeyError, TypeError, AttributeError):
            pass
    custom["recovered_from"] = str(mcap)
    writer = BagWriter(dest, custom_data=custom)
    ids: dict[int, int] = {}
    for cid, channel in sorted(scan.channels.items()):
        schema = scan.schemas.get(channel.schema_id)
        if schema is None:
            continue
        meta = channel.metadata
        try:
            qos = load_yaml(meta.get("offered_qos_profiles", "") or "[]") or []
        except yaml.YAMLError:
            qos = []
        ids[cid] = writer.add_channel(
            channel.topic,
            schema.name,
            offered_qos_profiles=qos,
            msgdef=bytes(schema.data).decode("utf-8"),
            type_description_hash=meta.get(
                "topic_type_hash", meta.get("type_description_hash", "")
            ),
        )
    messages.sort(key=operator.itemgetter(1))
    for cid, log, pub, data in messages:
        if cid in ids:
            writer.write(ids[cid], log, data, pub)
    writer.close()
    counts = writer.counts()
    kept = None
    if output is None and src.is_dir():
        kept = mcap.with_name(mcap.name + ".truncated")
        mcap.replace(kept)
        writer.mcap_path.replace(mcap)
        info = writer.metadata()
        info["relative_file_paths"] = [mcap.name]
        info["files"][0]["path"] = mcap.name
        (src / "metadata.yaml").write_text(
            dump_yaml(
                {"rosbag2_bagfile_information": info}, default_flow_style=False, sort_keys=False
            ),
            encoding="utf-8",
        )
        shutil.rmtree(dest)
    reason = scan.reason if not scan.complete else ""
    where = src if kept is not None else dest
    return RecoveryReport(src, False, counts, scan.chunks, scan.bad_chunks, reason, kept, where)
