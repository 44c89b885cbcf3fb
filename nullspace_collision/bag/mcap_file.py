# SPDX-License-Identifier: BSD-3-Clause
"""One MCAP file read with the ``mcap`` library, its errors re-raised naming file and offset.

``SeekingReader`` reads the summary (record size limit: the file's size; the file is
memory-mapped, so a corrupt length cannot allocate more than the file holds), ``Chunk`` and
``get_chunk_data_stream`` read, decompress and CRC-check chunks, ``NonSeekingReader`` reads
files without a complete summary front to back. The summary CRC, which ``SeekingReader``
does not check, is checked here.

Measured to matter, hence hand-written: :func:`_split` slices the wanted channels' payloads
out of a decompressed chunk with ``struct.unpack_from`` instead of ``breakup_chunk``, which
builds a record object per message of every channel. The joint states of the one-hour 250 Hz
bag of five topics that ``bench/throughput.py`` writes (174 MB) come out in 3.7 s through it,
23 s through ``breakup_chunk``, 35 s through ``SeekingReader.iter_messages`` and 7.8 s
through rosbags' MCAP reader (iterating that topic only; 2-core VM), while
``read_joint_states`` takes 6.7 s in all.
"""

from __future__ import annotations

from collections.abc import Container, Iterator
import contextlib
import mmap
from pathlib import Path
import struct
from typing import Any
import zlib

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Channel, Chunk, ChunkIndex, Footer, Schema
from mcap.stream_reader import get_chunk_data_stream
import zstandard

from ..exceptions import BagFormatError

__all__ = ['McapFile']

_MAGIC = b'\x89MCAP0\r\n'
_FOOTER = 9 + 20  # opcode and length, summary start, summary offset start, summary CRC
#: What mcap and the decompressors raise on corrupt input (MemoryError: zstd allocating the
#: content size a corrupt frame header claims).
_ERRORS = (McapError, ValueError, KeyError, IndexError, struct.error, RuntimeError,
           OverflowError, MemoryError, zstandard.ZstdError)
_OPLEN = struct.Struct('<BQ')
_MESSAGE = struct.Struct('<HIQQ')


class McapFile:
    """A read-only MCAP file (one storage file of a bag, or a bare ``.mcap``).

    ``schemas`` and ``channels`` are mcap records by id, ``counts`` the number of messages by
    channel id, ``start_ns`` and ``end_ns`` the earliest and latest log time (0 if none).

    Raises:
        BagFormatError: unreadable, not MCAP, truncated, corrupt footer or summary.
    """

    def __init__(self, path: str | Path) -> None:
        self.path, self._mm = Path(path), None
        try:
            with open(self.path, 'rb') as handle:
                head, size = handle.read(8), handle.seek(0, 2)
                if size >= 8 + 9 + _FOOTER + 8:  # magic, header, footer, magic
                    self._mm = mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ)
        except OSError as err:
            raise BagFormatError(f'{self.path}: cannot read the file: {err.strerror or err}') \
                from err
        if not head or head != _MAGIC[:len(head)]:
            raise BagFormatError(f'{self.path}: not an MCAP file (it does not start with the '
                                 f'MCAP magic)')
        if self._mm is None or self._mm[size - 8:] != _MAGIC:
            self.close()
            raise BagFormatError(
                f'{self.path}: truncated at byte {max(size - 8, 0)}: the file does not end with '
                f'the MCAP magic; the recording was probably not closed (recorder killed or '
                f'disk full); `mcap recover` (the mcap CLI) can rebuild the file')
        try:
            self._open(size)
        except BaseException:
            self.close()
            raise

    def _open(self, size: int) -> None:
        with self._errors('reading the summary') as buf:
            summary = SeekingReader(buf, validate_crcs=True, record_size_limit=size).get_summary()
            buf.seek(size - 8 - _FOOTER + 9)
            footer = Footer.read(ReadDataStream(buf))
            if summary and footer.summary_crc and footer.summary_crc != zlib.crc32(
                    buf[footer.summary_start:size - 12]):
                buf.seek(footer.summary_start)
                raise McapError(f'summary CRC mismatch (the footer says {footer.summary_crc})')
        self.schemas: dict[int, Schema] = dict(summary.schemas) if summary else {}
        self.channels: dict[int, Channel] = dict(summary.channels) if summary else {}
        stats, chunks = (summary.statistics, summary.chunk_indexes) if summary else (None, [])
        used = {c for index in chunks for c in index.message_index_offsets}
        used |= set(stats.channel_message_counts) if stats else set()
        complete = used <= set(self.channels) and all(
            c.schema_id in self.schemas for c in self.channels.values() if c.schema_id)
        self._chunks: list[ChunkIndex] = sorted(chunks, key=lambda c: c.chunk_start_offset) \
            if complete and self.channels else []
        if stats is not None and self._chunks:
            self.counts = dict(stats.channel_message_counts)
            self.start_ns, self.end_ns = (stats.message_start_time, stats.message_end_time) \
                if stats.message_count else (0, 0)
            return
        self.counts, times = {}, []  # schemas, channels and counts met as the file is read
        for channel_id, log_time, _ in self.messages():
            self.counts[channel_id] = self.counts.get(channel_id, 0) + 1
            times.append(log_time)
        self.start_ns, self.end_ns = min(times, default=0), max(times, default=0)

    def close(self) -> None:
        """Release the memory map (idempotent)."""
        if self._mm is not None:
            self._mm.close()
            self._mm = None

    def __enter__(self) -> McapFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextlib.contextmanager
    def _errors(self, what: str, offset: int | None = None) -> Iterator[Any]:
        """Yield the mapped file; re-raise mcap's errors as BagFormatError."""
        if self._mm is None:
            raise BagFormatError(f'{self.path}: the file is closed')
        try:
            yield self._mm
        except _ERRORS as err:
            where = self._mm.tell() if offset is None else offset
            msg = f'{self.path}: at byte {where}, {what}: {type(err).__name__}: {err}'
            raise BagFormatError(msg) from err

    def messages(self, channel_ids: Container[int] | None = None,
                 ) -> Iterator[tuple[int, int, bytes]]:
        """Yield ``(channel_id, log_time_ns, data)`` in file order, of ``channel_ids`` or all.

        Chunks that the chunk index shows to hold none of ``channel_ids`` are not read.

        Raises:
            BagFormatError: a chunk is truncated, does not decompress or fails its CRC; a
                message refers to an unknown channel (names the chunk's byte offset).
        """
        if not self._chunks:
            with self._errors('reading records front to back') as buf:
                buf.seek(0)
                reader = NonSeekingReader(buf, validate_crcs=True, record_size_limit=buf.size())
                for schema, channel, message in reader.iter_messages(log_time_order=False):
                    self.channels.setdefault(channel.id, channel)
                    if schema is not None:
                        self.schemas.setdefault(schema.id, schema)
                    if channel_ids is None or channel.id in channel_ids:
                        yield channel.id, message.log_time, message.data
        for index in self._chunks:
            held = index.message_index_offsets
            if channel_ids is not None and held and not any(c in channel_ids for c in held):
                continue
            where = f'Chunk record (compression {index.compression!r})'
            with self._errors(where, index.chunk_start_offset) as buf:
                buf.seek(index.chunk_start_offset + 9)
                stream, size = get_chunk_data_stream(Chunk.read(ReadDataStream(buf)), True)
                records = stream.read(size)
            yield from _split(records, self.channels, channel_ids,
                              f'{self.path}: at byte {index.chunk_start_offset}, {where}')


def _split(records: bytes, channels: Container[int], wanted: Container[int] | None,
           where: str) -> Iterator[tuple[int, int, bytes]]:
    """Yield the messages among a chunk's records (see the module docstring for why)."""
    pos, end, oplen, head = 0, len(records), _OPLEN.unpack_from, _MESSAGE.unpack_from
    while pos < end:
        if pos + 9 > end:
            raise BagFormatError(f'{where}: truncated record header at offset {pos}')
        (opcode, length), start = oplen(records, pos), pos
        pos += 9 + length
        if pos > end:
            raise BagFormatError(f'{where}: record at offset {start} of length {length} runs '
                                 f'past the end')
        if opcode != 0x05:  # not a Message
            continue
        if length < _MESSAGE.size:
            raise BagFormatError(f'{where}: Message at offset {start} is shorter than its header')
        channel_id, _, log_time, _ = head(records, start + 9)
        if channel_id not in channels:
            raise BagFormatError(f'{where}: Message at offset {start} on undefined channel '
                                 f'{channel_id}')
        if wanted is None or channel_id in wanted:
            yield channel_id, log_time, records[start + 9 + _MESSAGE.size:pos]
