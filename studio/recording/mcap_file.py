"""A small MCAP writer for fixed-layout messages, whose chunks are packed with numpy.

mcap's own `Writer.add_message` costs several microseconds of Python per message, and a session
writes one message per signal group per tick (~10,000 a second): on a loaded 2-core machine that
alone kept the recorder from keeping up. Here a chunk's message records are laid out as one numpy
structured array and written with a single `tobytes()`; every other record (header, schemas,
channels, metadata, chunks, indexes, statistics, summary offsets, footer) is mcap's own record class,
so the file is standard MCAP (spec: https://mcap.dev/spec) that mcap's readers, Foxglove and Rerun open.

Each finished chunk goes straight to the OS (the file is unbuffered): a kill -9 loses at most the
chunk being built. Message indexes are left out (optional in the spec; chunk indexes suffice).

Reading (`records`, `unpack_ticks`, `chunk_records`) goes front to back, so a file without its footer
reads too; a chunk in the packed layout is decoded with one `np.frombuffer`, any other one record
by record.
"""

from __future__ import annotations

import functools
import io
import struct
import zlib
from dataclasses import dataclass

import numpy as np
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Metadata, MetadataIndex, Schema,
                          Statistics, SummaryOffset)

MAGIC = b"\x89MCAP0\r\n"
MESSAGE_FIXED = 2 + 4 + 8 + 8  # channel id, sequence, log time, publish time
_MESSAGE_HEAD = [("op", "u1"), ("len", "<u8"), ("channel", "<u2"), ("sequence", "<u4"), ("log_time", "<u8"),
                 ("publish_time", "<u8")]


def _record_bytes(record) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


@dataclass
class ChunkOfMessages:
    """Tick-major message records for one chunk: for each tick, one message per channel."""

    data: bytes
    count: int
    start_ns: int
    end_ns: int
    per_channel: int


@functools.lru_cache(maxsize=16)
def _tick_dtype(payload_dtypes: tuple) -> np.dtype:
    """One tick's records: for each channel, the message head then its data (packed, no padding)."""
    fields = []
    for j, payload in enumerate(payload_dtypes):
        fields += [(f"{name}{j}", kind) for name, kind in _MESSAGE_HEAD] + [(f"data{j}", payload)]
    return np.dtype(fields)


class McapFile:
    """Writes an MCAP file to an unbuffered binary stream (`open(path, "xb", buffering=0)`)."""

    def __init__(self, stream, compression: str = "zstd", library: str = "rehab-studio"):
        self.stream, self.offset = stream, 0
        self.compression = compression if compression != "none" else ""
        self._compress = _compressor(self.compression)
        self.schemas: list[Schema] = []
        self.channels: list[Channel] = []
        self.chunk_indexes: list[ChunkIndex] = []
        self.metadata_indexes: list[MetadataIndex] = []
        self.message_counts: dict[int, int] = {}
        self.message_count, self.start_ns, self.end_ns = 0, None, 0
        self._write(MAGIC + _record_bytes(Header(profile="", library=library)))

    def _write(self, data: bytes) -> int:
        at = self.offset
        view = memoryview(data)
        while view:  # a raw stream may take less than all of it
            written = self.stream.write(view)
            view = view[written:]
        self.offset += len(data)
        return at

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self.schemas) + 1, data=data, encoding=encoding, name=name)
        self.schemas.append(schema)
        self._write(_record_bytes(schema))
        return schema.id

    def add_channel(self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]) -> int:
        channel = Channel(id=len(self.channels), topic=topic, message_encoding=message_encoding,
                          metadata=metadata, schema_id=schema_id)
        self.channels.append(channel)
        self.message_counts[channel.id] = 0
        self._write(_record_bytes(channel))
        return channel.id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        record = _record_bytes(Metadata(name=name, metadata=data))
        self.metadata_indexes.append(MetadataIndex(offset=self._write(record), length=len(record), name=name))

    def add_chunk(self, messages: ChunkOfMessages, channel_ids: list[int]) -> None:
        raw = messages.data
        data = self._compress(raw)
        chunk = _record_bytes(Chunk(compression=self.compression, data=data, message_start_time=messages.start_ns,
                                    message_end_time=messages.end_ns, uncompressed_crc=zlib.crc32(raw),
                                    uncompressed_size=len(raw)))
        at = self._write(chunk)
        self.chunk_indexes.append(ChunkIndex(
            chunk_length=len(chunk), chunk_start_offset=at, compression=self.compression,
            compressed_size=len(data), message_end_time=messages.end_ns, message_index_length=0,
            message_index_offsets={}, message_start_time=messages.start_ns, uncompressed_size=len(raw)))
        for cid in channel_ids:
            self.message_counts[cid] += messages.per_channel
        self.message_count += messages.count
        self.start_ns = messages.start_ns if self.start_ns is None else min(self.start_ns, messages.start_ns)
        self.end_ns = max(self.end_ns, messages.end_ns)

    def finish(self) -> None:
        """Data end, the summary section (schemas, channels, statistics, indexes, offsets), footer."""
        self._write(_record_bytes(DataEnd(data_section_crc=0)))
        summary_start = self.offset
        groups = [(Opcode.SCHEMA, self.schemas), (Opcode.CHANNEL, self.channels),
                  (Opcode.STATISTICS, [Statistics(
                      attachment_count=0, channel_count=len(self.channels),
                      channel_message_counts=dict(self.message_counts), chunk_count=len(self.chunk_indexes),
                      message_count=self.message_count, message_end_time=self.end_ns,
                      message_start_time=self.start_ns or 0, metadata_count=len(self.metadata_indexes),
                      schema_count=len(self.schemas))]),
                  (Opcode.CHUNK_INDEX, self.chunk_indexes), (Opcode.METADATA_INDEX, self.metadata_indexes)]
        summary, offsets = b"", []
        for opcode, records in groups:
            body = b"".join(_record_bytes(r) for r in records)
            if body:
                offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + len(summary),
                                             group_length=len(body)))
                summary += body
        summary_offset_start = summary_start + len(summary)
        summary += b"".join(_record_bytes(o) for o in offsets)
        self._write(summary)
        self._write(_record_bytes(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
                                         summary_crc=0)) + MAGIC)


def _compressor(compression: str):
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdCompressor().compress
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.compress
    if compression == "":
        return bytes
    raise ValueError(f"compression: must be zstd, lz4 or none, got {compression!r}")


# ---------------------------------------------------------------- reading

class McapFormatError(ValueError):
    """Not an MCAP file (bad magic); a file merely cut short is not an error."""


def records(f):
    """(opcode, body) of each top-level record, front to back, until the footer, the end of the
    file, or a record cut short by a kill (everything before it counts)."""
    if f.read(len(MAGIC)) != MAGIC:
        raise McapFormatError("not an MCAP file (no MCAP magic at the start)")
    while True:
        head = f.read(9)
        if len(head) < 9:
            return
        opcode, length = struct.unpack("<BQ", head)
        body = f.read(length)
        if len(body) < length:
            return
        yield opcode, body
        if opcode == Opcode.FOOTER:
            return


def chunk_data(body: bytes) -> bytes:
    """The uncompressed records of a Chunk record's body (start, end, size, crc, compression, records)."""
    uncompressed_size, = struct.unpack_from("<Q", body, 16)
    name_length, = struct.unpack_from("<I", body, 28)
    compression = bytes(body[32:32 + name_length]).decode()
    at = 32 + name_length
    records_length, = struct.unpack_from("<Q", body, at)
    data = memoryview(body)[at + 8:at + 8 + records_length]
    if len(data) != records_length:
        raise McapFormatError("a chunk's records are longer than the chunk")
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=uncompressed_size)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    if compression == "":
        return bytes(data)
    raise McapFormatError(f"chunk compression {compression!r} is not supported")


def channel_record(body: bytes) -> Channel:
    return Channel.read(ReadDataStream(io.BytesIO(body)))


class PackedLayout:
    """The recorder's tick-major chunk layout for a set of channels, and a quick test of a chunk."""

    def __init__(self, channel_ids: list[int], payload_dtypes: list[np.dtype]):
        self.channel_ids = list(channel_ids)
        self.dtype = _tick_dtype(tuple(payload_dtypes))
        expected = np.zeros(1, dtype=self.dtype)
        heads = []
        for j, (cid, payload) in enumerate(zip(channel_ids, payload_dtypes)):
            expected[f"op{j}"], expected[f"len{j}"], expected[f"channel{j}"] = (
                int(Opcode.MESSAGE), MESSAGE_FIXED + payload.itemsize, cid)
            offset = self.dtype.fields[f"op{j}"][1]
            heads.append(np.arange(offset, offset + 11))  # op (1), length (8), channel id (2)
        self._heads = np.concatenate(heads)
        self._template = expected
        self._expected = np.frombuffer(expected.tobytes(), np.uint8)[self._heads]

    def matches(self, data: bytes) -> bool:
        size = self.dtype.itemsize
        if not data or len(data) % size:
            return False
        rows = np.frombuffer(data, np.uint8).reshape(-1, size)
        return bool(np.array_equal(rows[:, self._heads], np.broadcast_to(self._expected, (len(rows), len(self._heads)))))

    def unpack(self, data: bytes) -> np.ndarray:
        return np.frombuffer(data, dtype=self.dtype)


class TickPacker(PackedLayout):
    """A chunk's message records for n ticks of fixed-layout channels, packed from the ring's rows
    in a few numpy calls, planned here once: each record byte is taken from a source row that holds
    the time (8 bytes), the sequence number (4), the values as <f8, then as <f4, then one tick's
    template (the heads, and each payload's constant bytes such as its CDR header): one gather.

    payloads[j]: channel j's (message dtype, its constant bytes, its value places: (byte offset in
    the message data, column of the values row, storage dtype '<f8' or '<f4')), as
    `signals.Channel` gives them."""

    def __init__(self, channel_ids: list[int], payloads: list[tuple[np.dtype, bytes, list]], width: int):
        super().__init__(channel_ids, [dtype for dtype, _, _ in payloads])
        self.width = width
        template = np.frombuffer(self._template.tobytes(), np.uint8).copy()
        f8, f4, constant_at = 12, 12 + 8 * width, 12 + 12 * width
        take = constant_at + np.arange(len(template))  # by default a byte is the template's
        fields = self.dtype.fields
        for j, (_, constant, places) in enumerate(payloads):
            data = fields[f"data{j}"][1]
            template[data:data + len(constant)] = np.frombuffer(constant, np.uint8)
            for name, at, size in (("log_time", 0, 8), ("publish_time", 0, 8), ("sequence", 8, 4)):
                start = fields[f"{name}{j}"][1]
                take[start:start + size] = np.arange(at, at + size)
            for offset, column, kind in places:
                size, base = (8, f8) if kind == "<f8" else (4, f4)
                take[data + offset:data + offset + size] = np.arange(base + column * size, base + (column + 1) * size)
        self._constant, self._take = template, take
        self._single = all(kind == "<f8" for _, _, places in payloads for _, _, kind in places)

    def pack(self, values: np.ndarray, times_ns: np.ndarray, first_sequence: int) -> ChunkOfMessages:
        """Message records for n ticks: values (n, width) float64, times_ns (n,) uint64."""
        n, w = len(times_ns), self.width
        source = np.empty((n, 12 + 12 * w + len(self._constant)), np.uint8)
        source[:, 0:8] = times_ns.astype("<u8").view(np.uint8).reshape(n, 8)
        source[:, 8:12] = np.arange(first_sequence, first_sequence + n, dtype=np.uint32).astype(
            "<u4").view(np.uint8).reshape(n, 4)
        f8 = np.ascontiguousarray(values, dtype="<f8")
        source[:, 12:12 + 8 * w] = f8.view(np.uint8).reshape(n, -1)
        if not self._single:
            source[:, 12 + 8 * w:12 + 12 * w] = f8.astype("<f4").view(np.uint8).reshape(n, -1)
        source[:, 12 + 12 * w:] = self._constant
        records = np.take(source, self._take, axis=1)
        return ChunkOfMessages(records.tobytes(), n * len(self.channel_ids), int(times_ns[0]), int(times_ns[-1]), n)


def chunk_records(data: bytes):
    """(opcode, body) of each record inside a chunk's uncompressed records."""
    at = 0
    while at + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, at)
        body = data[at + 9:at + 9 + length]
        at += 9 + length
        if len(body) == length:
            yield opcode, body


def message_record(body: bytes) -> tuple[int, int, bytes] | None:
    """(channel id, log time, data) of a Message record's body."""
    if len(body) < MESSAGE_FIXED:
        return None
    cid, _, log_time, _ = struct.unpack_from("<HIQQ", body)
    return cid, log_time, body[MESSAGE_FIXED:]
