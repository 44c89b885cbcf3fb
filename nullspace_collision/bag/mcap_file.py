# SPDX-License-Identifier: BSD-3-Clause
"""One MCAP file, read with the ``mcap`` library; its errors become :class:`BagFormatError`.

``mcap``'s :class:`~mcap.reader.SeekingReader` reads the summary (its record size limit set
to the file's size, the file memory-mapped so that a corrupt length never allocates more than
the file holds); :class:`~mcap.records.Chunk` and :func:`~mcap.stream_reader.
get_chunk_data_stream` read, decompress and CRC-check the chunks; files without a complete
summary are read front to back by its :class:`~mcap.reader.NonSeekingReader`. Every error of
the library is re-raised as :class:`BagFormatError` naming the file and the byte offset.

One part is this package's own, because it is measured to matter: the records inside a
decompressed chunk are split by :func:`_split` (``struct.unpack_from`` over the buffer, only
the wanted channels' payloads sliced out) instead of :func:`mcap.stream_reader.breakup_chunk`,
which builds a record object per message of every channel. Taking the joint states out of a
one-hour 250 Hz bag of five topics (174 MB) takes 3.7 s through :func:`_split`, 23 s through
``breakup_chunk`` and 35 s through ``SeekingReader.iter_messages`` (rosbags' MCAP reader:
7.8 s); ``read_joint_states`` itself takes 6.7 s (2-core VM).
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

__all__ = ['MAGIC', 'McapFile']

#: The 8 bytes that open and close every MCAP file.
MAGIC = b'\x89MCAP0\r\n'

_FOOTER = 9 + 20  # opcode, length, summary start, summary offset start, CRC
_MIN_SIZE = 8 + 9 + _FOOTER + 8  # magic, a header, the footer, magic

#: What the mcap library and the decompressors raise on corrupt input.
_ERRORS = (McapError, ValueError, KeyError, IndexError, struct.error, RuntimeError,
           OverflowError, zstandard.ZstdError)

_OPLEN = struct.Struct('<BQ')
_MESSAGE = struct.Struct('<HIQQ')


class McapFile:
    """A read-only MCAP file (one storage file of a bag, or a bare ``.mcap``).

    Attributes:
        path: the file.
        schemas: schema id -> :class:`mcap.records.Schema`.
        channels: channel id -> :class:`mcap.records.Channel`.
        counts: channel id -> number of messages.
        start_ns, end_ns: earliest and latest log time [ns] (0 without messages).

    Raises:
        BagFormatError: missing or unreadable file, not MCAP, truncated, corrupt footer or
            summary (names the file and the byte offset).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            with open(self.path, 'rb') as handle:
                head = handle.read(8)
                size = handle.seek(0, 2)
                self._mm = mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ) \
                    if size >= _MIN_SIZE else None
        except OSError as err:
            msg = f'{self.path}: cannot read the file: {err.strerror or err}'
            raise BagFormatError(msg) from err
        if not head or head != MAGIC[:len(head)]:
            msg = f'{self.path}: not an MCAP file (it does not start with the MCAP magic)'
            raise BagFormatError(msg)
        if self._mm is None or self._mm[size - 8:] != MAGIC:
            self.close()
            msg = (
                f'{self.path}: truncated at byte {max(size - 8, 0)}: the file does not end with '
                f'the MCAP magic; the recording was probably not closed (recorder killed or '
                f'disk full); `mcap recover` (the mcap CLI) can rebuild the file'
            )
            raise BagFormatError(msg)
        try:
            self._open(size)
        except BaseException:
            self.close()
            raise

    def _open(self, size: int) -> None:
        with self._errors('reading the summary') as buf:
            summary = SeekingReader(buf, validate_crcs=True, record_size_limit=size).get_summary()
            buf.seek(size - 8 - _FOOTER + 9)
            footer = Footer.read(ReadDataStream(buf))  # its summary CRC, unchecked by mcap
            if summary and footer.summary_crc and footer.summary_crc != zlib.crc32(
                    buf[footer.summary_start:size - 8 - 4]):
                buf.seek(footer.summary_start)
                raise McapError(f'summary CRC mismatch (the footer says {footer.summary_crc})')
        self.schemas: dict[int, Schema] = dict(summary.schemas) if summary else {}
        self.channels: dict[int, Channel] = dict(summary.channels) if summary else {}
        stats = summary.statistics if summary else None
        self._chunks: list[ChunkIndex] = []
        used = set(stats.channel_message_counts) if stats else set()
        for index in summary.chunk_indexes if summary else []:
            used.update(index.message_index_offsets)
        if summary and summary.chunk_indexes and self.channels and used <= set(self.channels) \
                and all(c.schema_id in self.schemas for c in self.channels.values()
                        if c.schema_id):
            self._chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        if stats is not None and self._chunks:
            self.counts = dict(stats.channel_message_counts)
            busy = stats.message_count > 0
            self.start_ns = stats.message_start_time if busy else 0
            self.end_ns = stats.message_end_time if busy else 0
            return
        # Without a complete summary, schemas, channels and counts are met as the file is read.
        self.counts, times = {}, []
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
        """Re-raise the mcap library's errors as BagFormatError naming file and offset."""
        if self._mm is None:
            msg = f'{self.path}: the file is closed'
            raise BagFormatError(msg)
        try:
            yield self._mm
        except _ERRORS as err:
            where = offset if offset is not None else self._mm.tell()
            msg = f'{self.path}: at byte {where}, {what}: {type(err).__name__}: {err}'
            raise BagFormatError(msg) from err

    def messages(
        self, channel_ids: Container[int] | None = None,
    ) -> Iterator[tuple[int, int, bytes]]:
        """Yield ``(channel_id, log_time_ns, data)`` in file order.

        With ``channel_ids`` given, chunks that the chunk index shows to hold none of them
        are not read (a camera topic does not slow down reading joint states).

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
            return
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


def _split(
    records: bytes, channels: Container[int], channel_ids: Container[int] | None, where: str,
) -> Iterator[tuple[int, int, bytes]]:
    """Yield the messages among a chunk's records (see the module docstring for why)."""
    pos, end = 0, len(records)
    oplen, head = _OPLEN.unpack_from, _MESSAGE.unpack_from
    while pos < end:
        if pos + 9 > end:
            msg = f'{where}: truncated record header at offset {pos} of its records'
            raise BagFormatError(msg)
        opcode, length = oplen(records, pos)
        start, pos = pos + 9, pos + 9 + length
        if pos > end:
            msg = f'{where}: record at offset {start - 9} of length {length} runs past the end'
            raise BagFormatError(msg)
        if opcode != 0x05:  # not a Message
            continue
        if length < _MESSAGE.size:
            msg = f'{where}: Message at offset {start - 9} is shorter than a message header'
            raise BagFormatError(msg)
        channel_id, _, log_time, _ = head(records, start)
        if channel_id not in channels:
            msg = f'{where}: Message at offset {start - 9} on undefined channel {channel_id}'
            raise BagFormatError(msg)
        if channel_ids is None or channel_id in channel_ids:
            yield channel_id, log_time, records[start + _MESSAGE.size:pos]
