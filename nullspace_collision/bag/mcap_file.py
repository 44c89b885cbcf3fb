# SPDX-License-Identifier: BSD-3-Clause
"""One MCAP file, read with the ``mcap`` library; its errors become :class:`BagFormatError`.

``mcap``'s :class:`~mcap.reader.SeekingReader` reads the header, footer and summary (schemas,
channels, statistics, chunk indexes), its record size limit set to the file's size; files
without a chunk index are read front to back by its :class:`~mcap.reader.NonSeekingReader`
with CRCs validated. Chunks are read as :class:`mcap.records.Chunk` records and checked against
their CRC, the summary against the footer's (which ``SeekingReader`` does not check). The file
is memory-mapped, so a corrupt length field can make a read come up short but never allocate
more than the file holds. Every error of the library is re-raised as :class:`BagFormatError`
naming the file and the byte offset.

One part is this package's own: the records inside a decompressed chunk are split by
:func:`_split` (``struct.unpack_from`` over the buffer) instead of
:func:`mcap.stream_reader.breakup_chunk`, which builds a record object per message. On a
4-minute 250 Hz bag of five topics the joint-state messages come out of the chunks at 270,000
samples/s through :func:`_split` and 46,000 through ``breakup_chunk`` (2-core VM); with
``breakup_chunk``, ``read_joint_states`` (135,000 samples/s) would be about three times slower.
"""

from __future__ import annotations

from collections.abc import Container, Iterator
import contextlib
import mmap
import os
from pathlib import Path
import struct
from typing import Any
import zlib

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Channel, Chunk, ChunkIndex, Footer, Schema, Statistics
import zstandard

from ..exceptions import BagFormatError

__all__ = ['MAGIC', 'McapFile']

#: The 8 bytes that open and close every MCAP file.
MAGIC = b'\x89MCAP0\r\n'

#: Magic, then at least a Header, a Footer (29 bytes) and the closing magic.
_FOOTER_SIZE = 9 + 20
_MIN_SIZE = 8 + 9 + _FOOTER_SIZE + 8

_RECOVER_HINT = (
    'the recording was probably not closed (recorder killed or disk full); '
    '`mcap recover` (the mcap CLI) can rebuild the file'
)

#: What the mcap library and the decompressors raise on corrupt input.
_ERRORS = (McapError, ValueError, KeyError, IndexError, struct.error, RuntimeError,
           OverflowError, zstandard.ZstdError)

_OPLEN = struct.Struct('<BQ')
_MESSAGE = struct.Struct('<HIQQ')
_OP_MESSAGE = 0x05


class McapFile:
    """A read-only MCAP file (one storage file of a bag, or a bare ``.mcap``).

    Attributes:
        path: the file.
        schemas: schema id -> :class:`mcap.records.Schema`.
        channels: channel id -> :class:`mcap.records.Channel`.
        statistics: :class:`mcap.records.Statistics` from the summary, or from a scan of the
            messages when the file has none.

    Raises:
        BagFormatError: missing or unreadable file, not MCAP, truncated, corrupt footer or
            summary (names the file and the byte offset).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._chunks: list[ChunkIndex] = []
        self._mm: mmap.mmap | None = None
        try:
            with open(self.path, 'rb') as handle:
                size = os.fstat(handle.fileno()).st_size
                head = handle.read(8)
                if size >= _MIN_SIZE:
                    self._mm = mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ)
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
                f'the MCAP magic; {_RECOVER_HINT}'
            )
            raise BagFormatError(msg)
        try:
            self._open(size)
        except BaseException:
            self.close()
            raise

    def _open(self, size: int) -> None:
        with self._errors('reading the summary'):
            reader = SeekingReader(self._buf, validate_crcs=True, record_size_limit=size)
            summary = reader.get_summary()
            self._check_summary_crc(size)
        self.schemas: dict[int, Schema] = dict(summary.schemas) if summary else {}
        self.channels: dict[int, Channel] = dict(summary.channels) if summary else {}
        stats = summary.statistics if summary else None
        indexes = summary.chunk_indexes if summary else []
        used = set(stats.channel_message_counts) if stats else set()
        for index in indexes:
            used.update(index.message_index_offsets)
        if indexes and self.channels and used <= set(self.channels) and all(
                c.schema_id in self.schemas for c in self.channels.values() if c.schema_id):
            self._chunks = sorted(indexes, key=lambda c: c.chunk_start_offset)
        # Without a complete summary, schemas and channels are met as the file is read.
        self.statistics = stats if stats is not None and self._chunks else self._scan()

    def _check_summary_crc(self, size: int) -> None:
        """Check the Footer's summary CRC, which mcap's SeekingReader does not."""
        buf, footer_at = self._buf, size - 8 - _FOOTER_SIZE
        buf.seek(footer_at + 9)
        footer = Footer.read(ReadDataStream(buf))
        if footer.summary_start and footer.summary_crc:
            if not 8 <= footer.summary_start <= footer_at:
                msg = f'summary_start {footer.summary_start} is outside the file'
                raise McapError(msg)
            crc = zlib.crc32(buf[footer.summary_start:footer_at + 9 + 16])
            if crc != footer.summary_crc:
                buf.seek(footer.summary_start)
                msg = f'summary CRC {crc:#010x}, the footer says {footer.summary_crc:#010x}'
                raise McapError(msg)

    # -- life cycle -------------------------------------------------------------------------

    def close(self) -> None:
        """Release the memory map (idempotent)."""
        if self._mm is not None:
            self._mm.close()
            self._mm = None

    def __enter__(self) -> McapFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def _buf(self) -> Any:
        if self._mm is None:
            msg = f'{self.path}: the file is closed'
            raise BagFormatError(msg)
        return self._mm

    @contextlib.contextmanager
    def _errors(self, what: str, offset: int | None = None) -> Iterator[None]:
        """Re-raise the mcap library's errors as BagFormatError naming file and offset."""
        try:
            yield
        except _ERRORS as err:
            where = offset if offset is not None else self._buf.tell()
            msg = f'{self.path}: at byte {where}, {what}: {type(err).__name__}: {err}'
            raise BagFormatError(msg) from err

    # -- messages ---------------------------------------------------------------------------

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
            yield from self._linear(channel_ids)
            return
        buf = self._buf
        for index in self._chunks:
            held = index.message_index_offsets
            if (channel_ids is not None and held and all(c in self.channels for c in held)
                    and not any(c in channel_ids for c in held)):
                continue
            where = f'Chunk record (compression {index.compression!r})'
            with self._errors(where, index.chunk_start_offset):
                buf.seek(index.chunk_start_offset + 9)
                records = _decompress(Chunk.read(ReadDataStream(buf)))
            yield from _split(records, self.channels, channel_ids,
                              f'{self.path}: at byte {index.chunk_start_offset}, {where}')

    def _linear(self, channel_ids: Container[int] | None) -> Iterator[tuple[int, int, bytes]]:
        """Read messages front to back with mcap's NonSeekingReader (no chunk index)."""
        buf = self._buf
        buf.seek(0)
        reader = NonSeekingReader(buf, validate_crcs=True, record_size_limit=buf.size())
        with self._errors('reading records front to back'):
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                self.channels.setdefault(channel.id, channel)
                if schema is not None:
                    self.schemas.setdefault(schema.id, schema)
                if channel_ids is None or channel.id in channel_ids:
                    yield channel.id, message.log_time, message.data

    def _scan(self) -> Statistics:
        """Count the messages of a file whose summary lacks statistics or is incomplete."""
        counts: dict[int, int] = {}
        times: list[int] = []
        for channel_id, log_time, _ in self.messages():
            counts[channel_id] = counts.get(channel_id, 0) + 1
            times.append(log_time)
        return Statistics(
            message_count=len(times), schema_count=len(self.schemas),
            channel_count=len(self.channels), attachment_count=0, metadata_count=0,
            chunk_count=len(self._chunks), message_start_time=min(times, default=0),
            message_end_time=max(times, default=0), channel_message_counts=counts,
        )


def _decompress(chunk: Chunk) -> bytes:
    """Return the chunk's records, decompressed as mcap does and CRC-checked."""
    if chunk.compression == 'zstd':
        records = zstandard.decompress(chunk.data, chunk.uncompressed_size)
    elif chunk.compression == 'lz4':
        import lz4.frame

        records = lz4.frame.decompress(chunk.data)
    elif chunk.compression == '':
        records = chunk.data
    else:
        msg = f'unsupported chunk compression {chunk.compression!r} (expected zstd, lz4 or none)'
        raise McapError(msg)
    if len(records) != chunk.uncompressed_size:
        msg = f'decompresses to {len(records)} bytes, the header says {chunk.uncompressed_size}'
        raise McapError(msg)
    if chunk.uncompressed_crc and zlib.crc32(records) != chunk.uncompressed_crc:
        msg = f'CRC mismatch (stored {chunk.uncompressed_crc:#010x})'
        raise McapError(msg)
    return bytes(records)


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
        start = pos + 9
        pos = start + length
        if pos > end:
            msg = f'{where}: record at offset {start - 9} of length {length} runs past the end'
            raise BagFormatError(msg)
        if opcode != _OP_MESSAGE:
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
