"""Reads the records of a wandb transaction log (`run-<id>.wandb`), the only file wandb 0.31
writes for an offline run.

Layout, as wandb 0.31 writes it (checked against real files in tests/test_report.py):

- a 7-byte file header: b":W&B", magic 0xBEE1 (uint16, little-endian), version 0 (uint8);
- then LevelDB-log framing in 32 KiB blocks counted from the start of the file (so the file
  header sits inside the first block). Each chunk has a 7-byte header: checksum (uint32 LE),
  payload length (uint16 LE), type (uint8: 1 full, 2 first, 3 middle, 4 last). A record too long
  for the rest of a block is split into first/middle.../last chunks; a block tail shorter than a
  chunk header is zero padding.
- The checksum is plain CRC-32 (IEEE, `zlib.crc32`) of the type byte followed by the payload,
  NOT LevelDB's masked CRC-32C.
- Each reassembled record is one protobuf `wandb.proto.wandb_internal_pb2.Record`.
"""

from __future__ import annotations

import struct
import warnings
import zlib
from collections.abc import Iterator
from pathlib import Path

FILE_HEADER = b":W&B" + struct.pack("<HB", 0xBEE1, 0)  # 7 bytes
BLOCK_SIZE = 32 * 1024
CHUNK_HEADER = struct.Struct("<IHB")  # checksum, length, type: 7 bytes
FULL, FIRST, MIDDLE, LAST = 1, 2, 3, 4


class RunFileError(ValueError):
    """A wandb run file that cannot be read: not a wandb file, or corrupt inside."""


class TruncatedRunWarning(UserWarning):
    """A wandb run file ends in a partial record (a run still being written, or killed)."""


def _chunk_checksum(chunk_type: int, payload: bytes) -> int:
    return zlib.crc32(payload, zlib.crc32(bytes([chunk_type])))


def iter_payloads(path: str | Path) -> Iterator[bytes]:
    """Yields the payload of every complete record in a wandb run file, in file order.

    Raises:
        RunFileError: the file is not a wandb run file, or a chunk inside it is corrupt
            (bad checksum, unknown type, length past its block, chunks out of order).

    Warns:
        TruncatedRunWarning: the file ends inside a record; the records before it are yielded.
    """
    path = Path(path)
    data = path.read_bytes()
    if data[: len(FILE_HEADER)] != FILE_HEADER:
        raise RunFileError(
            f"{path}: not a wandb run file (starts with {data[:7]!r}, expected {FILE_HEADER!r})"
        )
    pos = len(FILE_HEADER)
    pending: list[bytes] | None = None  # parts of a record split over blocks
    pending_start = 0  # byte where the pending record's first chunk starts
    while pos < len(data):
        block_left = BLOCK_SIZE - pos % BLOCK_SIZE
        if block_left < CHUNK_HEADER.size:  # zero padding at the end of a block
            if data[pos : pos + block_left].strip(b"\0"):
                raise RunFileError(f"{path}: non-zero padding at byte {pos}")
            pos += block_left
            continue
        if len(data) - pos < CHUNK_HEADER.size:
            _warn_truncated(path, pos, len(data), "a partial chunk header")
            return
        checksum, length, chunk_type = CHUNK_HEADER.unpack_from(data, pos)
        start = pos + CHUNK_HEADER.size
        if start + length > pos + block_left:
            raise RunFileError(
                f"{path}: chunk at byte {pos} claims {length} bytes, past the end of its block"
            )
        if start + length > len(data):
            _warn_truncated(path, pos, len(data), "a partial chunk")
            return
        payload = data[start : start + length]
        if chunk_type not in (FULL, FIRST, MIDDLE, LAST):
            raise RunFileError(f"{path}: unknown chunk type {chunk_type} at byte {pos}")
        if _chunk_checksum(chunk_type, payload) != checksum:
            raise RunFileError(f"{path}: checksum mismatch in the chunk at byte {pos} (corrupt)")
        if (chunk_type in (FULL, FIRST)) != (pending is None):
            raise RunFileError(f"{path}: chunk of type {chunk_type} out of order at byte {pos}")
        pos = start + length
        if chunk_type == FULL:
            yield payload
        elif chunk_type == FIRST:
            pending, pending_start = [payload], start - CHUNK_HEADER.size
        else:
            pending.append(payload)
            if chunk_type == LAST:
                yield b"".join(pending)
                pending = None
    if pending is not None:
        _warn_truncated(path, pending_start, len(data), "a record split over blocks")


def _warn_truncated(path: Path, pos: int, size: int, what: str) -> None:
    warnings.warn(
        f"{path}: ends in {what} at byte {pos} of {size} (run still being written, or killed); "
        "read the records before it",
        TruncatedRunWarning,
        stacklevel=3,
    )
