#!/usr/bin/env python3
"""Independent checker for gyrostar MCAP logs.

Reads each file with the official ``mcap`` Python package (never with any
gyrostar code) and checks that it is a complete, well-formed log:

* the file reads end to end with CRC validation: every chunk's CRC, the data
  section CRC (DataEnd), the summary section CRC (Footer) and every indexed
  attachment's CRC, wherever the writer filled one in (0 means "not computed"
  and is reported as a note);
* the footer and a summary section with a Statistics record are present, and
  the summary (statistics, channels, schemas, chunk / attachment / metadata
  indexes) agrees with what the data section really contains;
* every channel uses schema encoding ``jsonschema`` and message encoding
  ``json``; each channel's schema (taken from the file's own Schema record)
  passes ``check_schema`` and EVERY message validates against it;
* log times are plausible epoch nanoseconds (1990..2100, never zero-based)
  and non-decreasing per channel in file order;
* a metadata record named ``gyrostar`` with keys ``version`` and
  ``command_line`` and at least one attachment are present;
* ``foxglove.FrameTransform`` rotations have unit norm (to 1e-6) and
  foxglove timestamps are ``{sec, nsec}`` with 0 <= nsec < 1e9;
* ``--require-topic`` topics exist with >= 1 message, and
  ``--require-metadata`` metadata records exist.

Usage:
    check_mcap.py FILE.mcap [FILE.mcap ...] [--require-topic TOPIC ...]
                  [--require-metadata NAME ...] [--max-errors N]

Exit status: 0 when every file passes, 1 when any check fails, 2 on a usage
error.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import os
import struct
import sys
import warnings
import zlib
from collections import Counter, defaultdict, deque
from typing import Any, Callable, Deque, Dict, List, Optional, Tuple

try:
    import jsonschema
    import jsonschema.exceptions
    import jsonschema.validators
    from mcap.exceptions import EndOfFile
    from mcap.reader import make_reader
    from mcap.data_stream import ReadDataStream
    from mcap.records import (
        Attachment,
        Channel,
        Chunk,
        DataEnd,
        Footer,
        Header,
        Message,
        MessageIndex,
        Metadata,
        Schema,
    )
    from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk
except ImportError as exc:  # pragma: no cover - environment problem
    sys.stderr.write(
        f"check_mcap: cannot import {exc.name!r}: install tools/requirements.txt "
        "(python3 -m venv tools/.venv && tools/.venv/bin/pip install -r "
        "tools/requirements.txt)\n"
    )
    sys.exit(1)

MAGIC = b"\x89MCAP0\r\n"
OP_CHUNK = 0x06
OP_ATTACHMENT = 0x09
OP_FOOTER = 0x02
FOOTER_RECORD_SIZE = 1 + 8 + 8 + 8 + 4

# Plausible epoch-nanosecond window for log times: 1990-01-01 .. 2100-01-01 UTC.
MIN_LOG_TIME_NS = 631_152_000 * 1_000_000_000
MAX_LOG_TIME_NS = 4_102_444_800 * 1_000_000_000

UNIT_NORM_TOLERANCE = 1e-6
REQUIRED_GYROSTAR_METADATA_KEYS = ("version", "command_line")


def _reject_constant(name: str) -> Any:
    raise ValueError(f"non-standard JSON constant {name} (NaN/Infinity are not JSON)")


# One decoder for every message: json.loads(..., parse_constant=...) would
# build a new decoder per call.
_JSON_DECODER = json.JSONDecoder(parse_constant=_reject_constant)


def json_path(error: "jsonschema.exceptions.ValidationError") -> str:
    return error.json_path


def schema_path(error: "jsonschema.exceptions.ValidationError") -> str:
    return "/".join(str(p) for p in error.absolute_schema_path) or "(root)"


def is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def check_time_value(value: Any, where: str) -> List[str]:
    """A foxglove time: exactly {sec, nsec}, integers, 0 <= nsec < 1e9."""
    if not isinstance(value, dict):
        return [f"{where} is {type(value).__name__}, expected an object {{sec, nsec}}"]
    problems = []
    keys = set(value)
    if keys != {"sec", "nsec"}:
        problems.append(f"{where} has keys {sorted(keys)}, expected exactly ['nsec', 'sec']")
    sec = value.get("sec")
    nsec = value.get("nsec")
    if "sec" in value and not (is_int(sec) and sec >= 0):
        problems.append(f"{where}.sec = {sec!r} is not a non-negative integer")
    if "nsec" in value and not (is_int(nsec) and 0 <= nsec < 1_000_000_000):
        problems.append(f"{where}.nsec = {nsec!r} is not an integer in [0, 1e9)")
    return problems


def check_frame_transform(obj: Any, where: str = "$") -> List[str]:
    if not isinstance(obj, dict):
        return [f"{where} is not an object"]
    problems = check_time_value(obj.get("timestamp"), f"{where}.timestamp")
    rot = obj.get("rotation")
    if not isinstance(rot, dict):
        problems.append(f"{where}.rotation is missing or not an object")
        return problems
    comps = []
    for k in ("x", "y", "z", "w"):
        v = rot.get(k)
        if not is_number(v):
            problems.append(f"{where}.rotation.{k} = {v!r} is not a number")
            return problems
        comps.append(float(v))
    norm = math.sqrt(sum(c * c for c in comps))
    if not abs(norm - 1.0) <= UNIT_NORM_TOLERANCE:
        problems.append(
            f"{where}.rotation {{x,y,z,w}} = {comps} has norm {norm!r}, "
            f"|norm - 1| = {abs(norm - 1.0):.3g} > {UNIT_NORM_TOLERANCE:g}"
        )
    return problems


def check_frame_transforms(obj: Any) -> List[str]:
    if not isinstance(obj, dict) or not isinstance(obj.get("transforms"), list):
        return ["$.transforms is missing or not an array"]
    problems: List[str] = []
    for i, tf in enumerate(obj["transforms"]):
        problems.extend(check_frame_transform(tf, f"$.transforms[{i}]"))
    return problems


def check_foxglove_timestamp(obj: Any) -> List[str]:
    if isinstance(obj, dict) and "timestamp" in obj:
        return check_time_value(obj["timestamp"], "$.timestamp")
    return []


def extra_check_for(schema_name: str) -> Optional[Callable[[Any], List[str]]]:
    if schema_name == "foxglove.FrameTransform":
        return check_frame_transform
    if schema_name == "foxglove.FrameTransforms":
        return check_frame_transforms
    if schema_name.startswith("foxglove."):
        # e.g. foxglove.LocationFix: its timestamp is a foxglove time.
        return check_foxglove_timestamp
    return None


BATCH_SIZE = 4000

# Worker-side cache: (schema name, schema bytes) -> (validator, extra check).
_WORKER_VALIDATORS: Dict[Tuple[str, bytes], Tuple[Any, Any]] = {}


def _worker_validator(schema_name: str, schema_bytes: bytes):
    key = (schema_name, schema_bytes)
    cached = _WORKER_VALIDATORS.get(key)
    if cached is None:
        doc = json.loads(schema_bytes.decode("utf-8"))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # already reported by compile_schema
            cls = jsonschema.validators.validator_for(doc, default=jsonschema.Draft202012Validator)
        cached = (cls(doc), extra_check_for(schema_name))
        _WORKER_VALIDATORS[key] = cached
    return cached


def validate_batch(specs, items) -> List[Tuple[str, str, str]]:
    """Decode and validate messages; runs in a worker process.

    specs: {channel_id: (topic, schema_name, schema_bytes)}
    items: [(channel_id, index_in_channel, log_time, data)]
    Returns [(kind, topic, message)] for every problem found, in input order.
    """
    decode = _JSON_DECODER.decode
    best_match = jsonschema.exceptions.best_match
    problems: List[Tuple[str, str, str]] = []
    current = None
    validator = extra = None
    topic = schema_name = ""
    for cid, idx, t, data in items:
        if cid != current:
            current = cid
            topic, schema_name, schema_bytes = specs[cid]
            validator, extra = _worker_validator(schema_name, schema_bytes)
        try:
            obj = decode(data.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as exc:
            problems.append(("json", topic, f"topic {topic}: message #{idx} (log_time {t}) "
                             f"is not valid JSON: {exc}"))
            continue
        if not validator.is_valid(obj):
            err = best_match(validator.iter_errors(obj))
            problems.append((
                "schema", topic,
                f"topic {topic}: message #{idx} (log_time {t}) violates schema "
                f"{schema_name!r} at {json_path(err)}: {err.message} "
                f"[schema path: {schema_path(err)}]",
            ))
            continue
        if extra is not None:
            for problem in extra(obj):
                problems.append(("foxglove", topic, f"topic {topic}: message #{idx} "
                                 f"(log_time {t}) {schema_name}: {problem}"))
    return problems


class ChannelState:
    __slots__ = (
        "channel",
        "topic",
        "schema_name",
        "schema_bytes",
        "count",
        "last_time",
        "usable",
        "order_violations",
        "range_violations",
    )

    def __init__(self, channel: Channel, schema_name: str):
        self.channel = channel
        self.topic = channel.topic
        self.schema_name = schema_name
        self.schema_bytes = b""
        self.count = 0
        self.last_time: Optional[int] = None
        self.usable = False  # True once encodings and schema are fine
        self.order_violations = 0
        self.range_violations = 0


class FileChecker:
    def __init__(self, path: str, args: argparse.Namespace):
        self.path = path
        self.args = args
        self.errors: List[str] = []
        self.notes: List[str] = []
        self._error_counts: Counter = Counter()
        self._suppressed: Counter = Counter()
        self.crc_checked: List[str] = []
        # messages waiting to be validated, and batches handed to workers
        self._batch_items: List[Tuple[int, int, int, bytes]] = []
        self._batch_specs: Dict[int, Tuple[str, str, bytes]] = {}
        self._pending: Deque[Any] = deque()

    # ---------------------------------------------------------------- output
    def error(self, msg: str, key: Any = None) -> None:
        """Record an error; at most --max-errors per key are kept verbatim."""
        if key is not None:
            self._error_counts[key] += 1
            if self._error_counts[key] > self.args.max_errors:
                self._suppressed[key] += 1
                return
        self.errors.append(f"{self.path}: {msg}")

    def note(self, msg: str) -> None:
        self.notes.append(msg)

    # ------------------------------------------------------------------ run
    def run(self) -> bool:
        if not os.path.isfile(self.path):
            self.error("no such file")
            return False
        try:
            self.size = os.path.getsize(self.path)
            self.check_index_view()
            self.check_linear()
            if self.summary is not None and self.linear_ok:
                self.cross_check()
            self.check_requirements()
        except Exception as exc:  # noqa: BLE001 - report anything unexpected
            self.error(f"internal checker failure: {type(exc).__name__}: {exc}")
        for key, n in sorted(self._suppressed.items(), key=lambda kv: str(kv[0])):
            self.errors.append(f"{self.path}: ... and {n} more error(s) of the same kind ({key_str(key)})")
        return not self.errors

    # ---------------------------------------------- index (make_reader) view
    def check_index_view(self) -> None:
        """Header, footer, summary, metadata and attachments via make_reader."""
        self.summary = None
        self.indexed_metadata: List[Metadata] = []
        self.indexed_attachments: List[Attachment] = []
        self.header: Optional[Header] = None
        with open(self.path, "rb") as f:
            try:
                reader = make_reader(f, validate_crcs=True)
                self.header = reader.get_header()
            except Exception as exc:  # noqa: BLE001
                self.error(f"cannot read MCAP header: {describe(exc)}")
                return
            f.seek(max(0, self.size - len(MAGIC)))
            if self.size < 2 * len(MAGIC) + FOOTER_RECORD_SIZE or f.read(len(MAGIC)) != MAGIC:
                self.error(
                    "file does not end with the MCAP magic: no footer "
                    "(file truncated or writer not finished?)"
                )
                return
            try:
                self.summary = reader.get_summary()
            except Exception as exc:  # noqa: BLE001
                self.error(
                    "cannot read footer/summary (file truncated or writer not finished?): "
                    f"{describe(exc)}"
                )
                self.summary = None
                return
            if self.summary is None:
                self.error("footer says there is no summary section (summary_start = 0)")
                return
            if self.summary.statistics is None:
                self.error("summary section has no Statistics record")
            self.check_footer_crc(f)
            try:
                self.indexed_metadata = list(reader.iter_metadata())
            except Exception as exc:  # noqa: BLE001
                self.error(f"cannot read indexed metadata: {describe(exc)}")
            try:
                self.indexed_attachments = list(reader.iter_attachments())
            except Exception as exc:  # noqa: BLE001
                self.error(f"cannot read indexed attachments: {describe(exc)}")
            self.check_attachment_crcs(f)
            self.check_chunk_indexes(f)

    def check_footer_crc(self, f: io.BufferedReader) -> None:
        f.seek(self.size - len(MAGIC) - FOOTER_RECORD_SIZE)
        raw = f.read(FOOTER_RECORD_SIZE)
        opcode, length, summary_start, _summary_offset_start, summary_crc = struct.unpack(
            "<BQQQI", raw
        )
        if opcode != OP_FOOTER or length != 20:
            self.error(f"footer record malformed (opcode {opcode:#x}, length {length})")
            return
        if summary_crc == 0:
            self.note("summary CRC not written")
            return
        f.seek(summary_start)
        data = f.read(self.size - len(MAGIC) - 4 - summary_start)
        actual = zlib.crc32(data)
        if actual != summary_crc:
            self.error(
                f"summary section CRC mismatch: footer says {summary_crc:#010x}, "
                f"computed {actual:#010x}"
            )
        else:
            self.crc_checked.append("summary")

    def check_attachment_crcs(self, f: io.BufferedReader) -> None:
        for idx in self.summary.attachment_indexes:
            f.seek(idx.offset)
            raw = f.read(idx.length)
            if len(raw) != idx.length or raw[0] != OP_ATTACHMENT:
                self.error(
                    f"attachment index for {idx.name!r} points at offset {idx.offset} "
                    "which is not an attachment record"
                )
                continue
            (crc,) = struct.unpack("<I", raw[-4:])
            if crc == 0:
                self.note(f"attachment {idx.name!r} has no CRC")
                continue
            actual = zlib.crc32(raw[9:-4])
            if actual != crc:
                self.error(
                    f"attachment {idx.name!r} CRC mismatch: record says {crc:#010x}, "
                    f"computed {actual:#010x}"
                )
            elif "attachments" not in self.crc_checked:
                self.crc_checked.append("attachments")

    def check_chunk_indexes(self, f: io.BufferedReader) -> None:
        """Each ChunkIndex must point at a Chunk record that matches it."""
        for i, ci in enumerate(self.summary.chunk_indexes):
            f.seek(ci.chunk_start_offset)
            head = f.read(9)
            if len(head) != 9:
                self.error(f"chunk index #{i} points past the end of the file")
                continue
            opcode, length = struct.unpack("<BQ", head)
            if opcode != OP_CHUNK or length + 9 != ci.chunk_length:
                self.error(
                    f"chunk index #{i} (offset {ci.chunk_start_offset}) does not point at a "
                    f"chunk record of length {ci.chunk_length} (found opcode {opcode:#x}, "
                    f"length {length + 9})"
                )
                continue
            chunk = Chunk.read(ReadDataStream(f))
            mismatches = [
                name
                for name, a, b in (
                    ("message_start_time", chunk.message_start_time, ci.message_start_time),
                    ("message_end_time", chunk.message_end_time, ci.message_end_time),
                    ("compression", chunk.compression, ci.compression),
                    ("uncompressed_size", chunk.uncompressed_size, ci.uncompressed_size),
                    ("compressed_size", len(chunk.data), ci.compressed_size),
                )
                if a != b
            ]
            if mismatches:
                self.error(f"chunk index #{i} disagrees with its chunk on {', '.join(mismatches)}")

    # -------------------------------------------------- linear (full) pass
    def check_linear(self) -> None:
        """Read every record in file order with CRC validation."""
        self.linear_ok = False
        self.schemas: Dict[int, Schema] = {}
        self.channels: Dict[int, ChannelState] = {}
        self.summary_schemas: Dict[int, Schema] = {}
        self.summary_channels: Dict[int, Channel] = {}
        self.metadata: List[Metadata] = []
        self.attachments: List[Attachment] = []
        self.chunks: List[str] = []  # compression of each chunk, in file order
        self.message_count = 0
        self.min_time: Optional[int] = None
        self.max_time: Optional[int] = None
        self.data_end: Optional[DataEnd] = None
        self.chunks_with_message_index = 0
        in_summary = False
        # per-channel log times of the last chunk, for its MessageIndex records
        last_chunk_times: Optional[Dict[int, List[int]]] = None
        last_chunk_seen_indexes: Dict[int, List[int]] = {}
        where = "data section"
        with open(self.path, "rb") as f:
            stream = StreamReader(f, validate_crcs=True, emit_chunks=True)
            try:
                for rec in stream.records:
                    t = type(rec)
                    if t is MessageIndex:
                        if last_chunk_times is None:
                            self.error("MessageIndex record not directly after a chunk")
                        else:
                            last_chunk_seen_indexes[rec.channel_id] = sorted(
                                ts for ts, _off in rec.records
                            )
                        continue
                    if last_chunk_times is not None:
                        self.finish_chunk_index(last_chunk_times, last_chunk_seen_indexes)
                        last_chunk_times = None
                        last_chunk_seen_indexes = {}
                    if t is Chunk:
                        if in_summary:
                            self.error("Chunk record after DataEnd")
                        where = f"chunk #{len(self.chunks)}"
                        last_chunk_times = self.handle_chunk(rec)
                        where = "data section"
                    elif t is Message:
                        if in_summary:
                            self.error("Message record after DataEnd")
                        self.handle_messages((rec,), None)
                    elif t is Schema:
                        self.handle_schema(rec, in_summary)
                    elif t is Channel:
                        self.handle_channel(rec, in_summary)
                    elif t is Metadata:
                        if in_summary:
                            self.error("Metadata record after DataEnd")
                        self.metadata.append(rec)
                    elif t is Attachment:
                        if in_summary:
                            self.error("Attachment record after DataEnd")
                        self.attachments.append(rec)
                    elif t is DataEnd:
                        self.data_end = rec
                        in_summary = True
                        where = "summary section"
                    elif t is Footer:
                        pass
                    # Header, Statistics, indexes, SummaryOffset: read via make_reader
                if last_chunk_times is not None:
                    self.finish_chunk_index(last_chunk_times, last_chunk_seen_indexes)
                trailing = f.read(1)
                if trailing:
                    self.error("trailing bytes after the closing magic")
            except CRCValidationError as exc:
                self.error(f"CRC check failed in {where}: {exc}")
                return
            except EndOfFile:
                self.error(
                    f"unexpected end of file in {where} after {self.message_count} messages "
                    "(file truncated or writer not finished?)"
                )
                return
            except Exception as exc:  # noqa: BLE001
                self.error(
                    f"cannot read {where} after {self.message_count} messages: {describe(exc)}"
                )
                return
            finally:
                # validate what was read, even when reading stopped early
                self.drain_batches()
        for st in self.channels.values():
            if st.range_violations > 1:
                self.error(f"topic {st.topic}: {st.range_violations} of {st.count} messages "
                           "have implausible log times")
            if st.order_violations > 1:
                self.error(f"topic {st.topic}: {st.order_violations} messages in total go "
                           "back in log time")
        if self.data_end is None:
            self.error("no DataEnd record")
            return
        if self.data_end.data_section_crc == 0:
            self.note("data section CRC not written")
        else:
            self.crc_checked.append("data section")
        self.linear_ok = True

    def finish_chunk_index(
        self, times: Dict[int, List[int]], seen: Dict[int, List[int]]
    ) -> None:
        if not seen:
            return  # message indexes are optional
        self.chunks_with_message_index += 1
        n = len(self.chunks) - 1
        for cid in sorted(set(times) | set(seen)):
            expect = sorted(times.get(cid, []))
            got = seen.get(cid)
            if got is None:
                self.error(f"chunk #{n}: no MessageIndex for channel {cid}", key="message-index")
            elif got != expect:
                self.error(
                    f"chunk #{n}: MessageIndex for channel {cid} lists {len(got)} log times, "
                    f"chunk holds {len(expect)} messages"
                    + ("" if len(got) != len(expect) else " with different log times"),
                    key="message-index",
                )

    def handle_chunk(self, chunk: Chunk) -> Dict[int, List[int]]:
        records = breakup_chunk(chunk, validate_crc=True)
        if chunk.uncompressed_crc != 0 and "chunks" not in self.crc_checked:
            self.crc_checked.append("chunks")
        times: Dict[int, List[int]] = defaultdict(list)
        msgs: List[Message] = []
        for r in records:
            t = type(r)
            if t is Message:
                msgs.append(r)
                times[r.channel_id].append(r.log_time)
            else:
                if msgs:
                    self.handle_messages(msgs, chunk)
                    msgs = []
                if t is Schema:
                    self.handle_schema(r, False)
                elif t is Channel:
                    self.handle_channel(r, False)
        if msgs:
            self.handle_messages(msgs, chunk)
        n = len(self.chunks)
        self.chunks.append(chunk.compression or "none")
        if times:
            lo = min(min(v) for v in times.values())
            hi = max(max(v) for v in times.values())
            if (lo, hi) != (chunk.message_start_time, chunk.message_end_time):
                self.error(
                    f"chunk #{n}: header says messages span [{chunk.message_start_time}, "
                    f"{chunk.message_end_time}] but they span [{lo}, {hi}]"
                )
        return times

    def handle_schema(self, schema: Schema, in_summary: bool) -> None:
        if in_summary:
            self.summary_schemas[schema.id] = schema
            return
        old = self.schemas.get(schema.id)
        if old is not None:
            if (old.name, old.encoding, old.data) != (schema.name, schema.encoding, schema.data):
                self.error(f"schema id {schema.id} redefined with different content")
            return
        if schema.id == 0:
            self.error("schema record with reserved id 0")
        self.schemas[schema.id] = schema

    def handle_channel(self, channel: Channel, in_summary: bool) -> None:
        if in_summary:
            self.summary_channels[channel.id] = channel
            return
        old = self.channels.get(channel.id)
        if old is not None:
            o = old.channel
            if (o.topic, o.message_encoding, o.schema_id, o.metadata) != (
                channel.topic,
                channel.message_encoding,
                channel.schema_id,
                channel.metadata,
            ):
                self.error(f"channel id {channel.id} redefined with different content")
            return
        schema = self.schemas.get(channel.schema_id) if channel.schema_id else None
        st = ChannelState(channel, schema.name if schema else "(none)")
        self.channels[channel.id] = st
        topic = channel.topic
        if channel.message_encoding != "json":
            self.error(
                f"topic {topic}: message encoding is {channel.message_encoding!r}, expected 'json'"
            )
            return
        if channel.schema_id == 0:
            self.error(f"topic {topic}: channel has no schema (schema_id 0)")
            return
        if schema is None:
            self.error(f"topic {topic}: channel refers to schema id {channel.schema_id}, "
                       "which is not defined before it")
            return
        if schema.encoding != "jsonschema":
            self.error(
                f"topic {topic}: schema {schema.name!r} encoding is {schema.encoding!r}, "
                "expected 'jsonschema'"
            )
            return
        if not schema.name:
            self.error(f"topic {topic}: schema id {schema.id} has an empty name")
        validator = self.compile_schema(schema, topic)
        if validator is None:
            return
        st.schema_bytes = bytes(schema.data)
        st.usable = True

    def compile_schema(self, schema: Schema, topic: str):
        cache = self.__dict__.setdefault("_validator_cache", {})
        if schema.id in cache:
            return cache[schema.id]
        validator = None
        try:
            doc = json.loads(bytes(schema.data).decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as exc:
            self.error(f"topic {topic}: schema {schema.name!r} is not valid JSON: {exc}")
        else:
            try:
                with warnings.catch_warnings():
                    # validator_for warns (and falls back) on an unknown $schema
                    warnings.simplefilter("error")
                    cls = jsonschema.validators.validator_for(
                        doc, default=jsonschema.Draft202012Validator
                    )
                cls.check_schema(doc)
                validator = cls(doc)
            except jsonschema.exceptions.SchemaError as exc:
                self.error(
                    f"topic {topic}: schema {schema.name!r} is not a valid JSON Schema: "
                    f"{exc.message} (at {schema_path(exc)})"
                )
            except Exception as exc:  # noqa: BLE001 (e.g. unknown $schema)
                self.error(f"topic {topic}: schema {schema.name!r} cannot be compiled: {describe(exc)}")
        cache[schema.id] = validator
        return validator

    def handle_messages(self, msgs, chunk: Optional[Chunk]) -> None:
        """Per-message bookkeeping in file order; JSON decoding and schema
        validation of every message happen in validate_batch()."""
        channels = self.channels
        lo_ok, hi_ok = MIN_LOG_TIME_NS, MAX_LOG_TIME_NS
        items = self._batch_items
        specs = self._batch_specs
        for m in msgs:
            st = channels.get(m.channel_id)
            t = m.log_time
            self.message_count += 1
            if self.min_time is None or t < self.min_time:
                self.min_time = t
            if self.max_time is None or t > self.max_time:
                self.max_time = t
            if st is None:
                self.error(
                    f"message with unknown channel id {m.channel_id} (log_time {t})",
                    key=("unknown-channel", m.channel_id),
                )
                continue
            idx = st.count
            st.count = idx + 1
            if not (lo_ok <= t <= hi_ok):
                st.range_violations += 1
                if st.range_violations == 1:
                    self.error(
                        f"topic {st.topic}: message #{idx} log_time {t} is not plausible "
                        "epoch nanoseconds (expected 1990..2100; zero-based or wrong unit?)"
                    )
            last = st.last_time
            if last is not None and t < last:
                st.order_violations += 1
                if st.order_violations == 1:
                    self.error(
                        f"topic {st.topic}: message #{idx} log_time {t} is before the previous "
                        f"message's log_time {last} (log times must be non-decreasing per channel)"
                    )
            st.last_time = t
            if not st.usable:
                continue
            if m.channel_id not in specs:
                specs[m.channel_id] = (st.topic, st.schema_name, st.schema_bytes)
            items.append((m.channel_id, idx, t, m.data))
            if len(items) >= BATCH_SIZE:
                self.flush_batch()
                items = self._batch_items
                specs = self._batch_specs

    def flush_batch(self) -> None:
        """Hand the collected messages to a worker (or validate them here)."""
        if not self._batch_items:
            return
        specs, items = self._batch_specs, self._batch_items
        self._batch_specs, self._batch_items = {}, []
        pool = self.args.pool
        if pool is None:
            self.take_problems(validate_batch(specs, items))
            return
        self._pending.append(pool.apply_async(validate_batch, (specs, items)))
        while len(self._pending) > 2 * self.args.jobs:
            self.take_problems(self._pending.popleft().get())

    def drain_batches(self) -> None:
        self.flush_batch()
        while self._pending:
            self.take_problems(self._pending.popleft().get())

    def take_problems(self, problems) -> None:
        for kind, topic, text in problems:
            self.error(text, key=(kind, topic))

    # ------------------------------------------------- summary cross-checks
    def cross_check(self) -> None:
        s = self.summary
        stats = s.statistics
        n_chunks = len(self.chunks)
        chan_counts = {cid: st.count for cid, st in self.channels.items()}
        if stats is not None:
            expect = {
                "message_count": self.message_count,
                "schema_count": len(self.schemas),
                "channel_count": len(self.channels),
                "attachment_count": len(self.attachments),
                "metadata_count": len(self.metadata),
                "chunk_count": n_chunks,
            }
            if self.message_count:
                expect["message_start_time"] = self.min_time
                expect["message_end_time"] = self.max_time
            for name, actual in expect.items():
                claimed = getattr(stats, name)
                if claimed != actual:
                    self.error(f"statistics.{name} = {claimed}, but the file holds {actual}")
            claimed_counts = {k: v for k, v in stats.channel_message_counts.items()}
            nonzero = {k: v for k, v in chan_counts.items() if v}
            if {k: v for k, v in claimed_counts.items() if v} != nonzero:
                for cid in sorted(set(claimed_counts) | set(chan_counts)):
                    a, b = claimed_counts.get(cid, 0), chan_counts.get(cid, 0)
                    if a != b:
                        topic = self.channels[cid].topic if cid in self.channels else "?"
                        self.error(
                            f"statistics.channel_message_counts[{cid}] ({topic}) = {a}, "
                            f"but the file holds {b}"
                        )
        # channels / schemas repeated in the summary must match the data section
        for cid, st in self.channels.items():
            sc = s.channels.get(cid)
            if sc is None:
                self.error(f"topic {st.topic}: channel id {cid} is missing from the summary")
                continue
            c = st.channel
            if (sc.topic, sc.message_encoding, sc.schema_id, sc.metadata) != (
                c.topic, c.message_encoding, c.schema_id, c.metadata
            ):
                self.error(f"topic {st.topic}: summary copy of channel {cid} differs")
        for cid in s.channels:
            if cid not in self.channels:
                self.error(f"summary lists channel id {cid} that the data section never defines")
        for sid, sch in self.schemas.items():
            ss = s.schemas.get(sid)
            if ss is None:
                self.error(f"schema {sch.name!r} (id {sid}) is missing from the summary")
            elif (ss.name, ss.encoding, bytes(ss.data)) != (sch.name, sch.encoding, bytes(sch.data)):
                self.error(f"summary copy of schema {sch.name!r} (id {sid}) differs")
        # chunk indexes: one per chunk
        if n_chunks and len(s.chunk_indexes) != n_chunks:
            self.error(f"summary has {len(s.chunk_indexes)} chunk indexes for {n_chunks} chunks")
        # attachments and metadata must be indexed
        names = sorted(a.name for a in self.attachments)
        if sorted(a.name for a in self.indexed_attachments) != names:
            self.error(
                f"attachment index lists {sorted(a.name for a in self.indexed_attachments)}, "
                f"data section has {names}"
            )
        names = sorted(m.name for m in self.metadata)
        if sorted(m.name for m in self.indexed_metadata) != names:
            self.error(
                f"metadata index lists {sorted(m.name for m in self.indexed_metadata)}, "
                f"data section has {names}"
            )

    # ------------------------------------------------- content requirements
    def check_requirements(self) -> None:
        if not self.linear_ok:
            return
        by_name: Dict[str, List[Metadata]] = defaultdict(list)
        for m in self.metadata:
            by_name[m.name].append(m)
        gy = by_name.get("gyrostar")
        if self.args.foreign:
            pass  # another tool's log: no gyrostar provenance to check
        elif not gy:
            self.error(
                f"no metadata record named 'gyrostar' (found: {sorted(by_name) or 'none'})"
            )
        else:
            keys = set()
            for m in gy:
                keys |= set(m.metadata)
            missing = [k for k in REQUIRED_GYROSTAR_METADATA_KEYS if k not in keys]
            if missing:
                self.error(
                    f"metadata 'gyrostar' lacks key(s) {missing} (has {sorted(keys)})"
                )
            for m in gy:
                if "version" in m.metadata and not m.metadata["version"].strip():
                    self.error("metadata 'gyrostar' has an empty 'version'")
        for name in self.args.require_metadata:
            if name not in by_name:
                self.error(f"required metadata record {name!r} is missing "
                           f"(found: {sorted(by_name) or 'none'})")
        if not self.attachments and not self.args.foreign:
            self.error("no attachment (expected at least one)")
        topic_counts: Dict[str, int] = defaultdict(int)
        for st in self.channels.values():
            topic_counts[st.topic] += st.count
        for topic in self.args.require_topic:
            if topic not in topic_counts:
                self.error(f"required topic {topic} is missing "
                           f"(topics: {', '.join(sorted(topic_counts)) or 'none'})")
            elif topic_counts[topic] == 0:
                self.error(f"required topic {topic} has no messages")

    # --------------------------------------------------------------- report
    def report(self) -> None:
        if not getattr(self, "linear_ok", False):
            return
        comp = Counter(self.chunks)
        crcs = ", ".join(self.crc_checked) or "none"
        print(
            f"{self.path}: {self.message_count} messages on {len(self.channels)} channels, "
            f"{len(self.chunks)} chunks ({', '.join(f'{k}: {v}' for k, v in sorted(comp.items())) or '-'}), "
            f"{len(self.attachments)} attachment(s) {[a.name for a in self.attachments]}, "
            f"metadata {sorted(m.name for m in self.metadata)}; CRCs verified: {crcs}"
            + (f"; notes: {'; '.join(self.notes)}" if self.notes else "")
        )
        rows = sorted(self.channels.values(), key=lambda st: (st.topic, st.channel.id))
        w_topic = max([len(st.topic) for st in rows] + [5])
        w_schema = max([len(st.schema_name) for st in rows] + [6])
        for st in rows:
            print(f"  {st.topic:<{w_topic}}  {st.schema_name:<{w_schema}}  {st.count:>9}")


def key_str(key: Any) -> str:
    if isinstance(key, tuple):
        return " ".join(str(k) for k in key)
    return str(key)


def describe(exc: BaseException) -> str:
    if isinstance(exc, struct.error):
        return f"record cut short or malformed (struct.error: {exc})"
    text = str(exc)
    if isinstance(exc, EndOfFile) or not text:
        text = {EndOfFile: "unexpected end of file"}.get(type(exc), "")
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def flatten(values: Optional[List[List[str]]]) -> List[str]:
    return [v for group in (values or []) for v in group]


def main(argv: Optional[List[str]] = None) -> int:
    parser = argparse.ArgumentParser(
        description="Independent checker for gyrostar MCAP logs (official mcap + jsonschema).",
    )
    parser.add_argument("files", nargs="+", metavar="FILE.mcap")
    parser.add_argument(
        "--require-topic", action="append", nargs="+", metavar="TOPIC", default=[],
        help="topic that must exist with at least one message (repeatable)",
    )
    parser.add_argument(
        "--require-metadata", action="append", nargs="+", metavar="NAME", default=[],
        help="metadata record name that must exist (repeatable)",
    )
    parser.add_argument(
        "--foreign", action="store_true",
        help="a log written by another tool: skip the checks of gyrostar's own provenance "
        "(the 'gyrostar' metadata record and the config attachment)",
    )
    parser.add_argument(
        "--jobs", "-j", type=int, default=0, metavar="N",
        help="worker processes for JSON Schema validation (default: number of CPUs; 1: none)",
    )
    parser.add_argument(
        "--max-errors", type=int, default=5, metavar="N",
        help="errors of one kind (e.g. schema violations on one topic) printed per file (default 5)",
    )
    args = parser.parse_args(argv)
    args.require_topic = flatten(args.require_topic)
    args.require_metadata = flatten(args.require_metadata)

    if args.jobs <= 0:
        args.jobs = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    args.pool = None
    if args.jobs > 1:
        import multiprocessing

        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("fork" if "fork" in methods else None)
        args.pool = ctx.Pool(args.jobs)
    try:
        return check_all(args)
    finally:
        if args.pool is not None:
            args.pool.terminate()
            args.pool.join()


def check_all(args: argparse.Namespace) -> int:
    failed = 0
    for path in args.files:
        checker = FileChecker(path, args)
        ok = checker.run()
        checker.report()
        sys.stdout.flush()
        if not ok:
            failed += 1
            for e in checker.errors:
                print(f"check_mcap: ERROR: {e}", file=sys.stderr)
            print(f"check_mcap: {path}: FAILED ({len(checker.errors)} error line(s))",
                  file=sys.stderr)
            sys.stderr.flush()
    n = len(args.files)
    if failed:
        print(f"check_mcap: {failed} of {n} files FAILED", file=sys.stderr)
        return 1
    print(f"check_mcap: {n} files OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
