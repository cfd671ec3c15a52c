"""A chunked ROS2 MCAP read straight from its chunks: :class:`McapCdrBackend`, the reader
:func:`gatsbi_cli.logs.formats.open_backend` picks for such a file, and :class:`ChunkedMcap`,
its messages in log-time order.

For an MCAP with a summary (chunk indexes), this reads only the chunks that hold a wanted
channel inside the time window, decompresses each once (zstd, lz4 or none), walks its records
with :mod:`struct` and yields ``(channel id, log time ns, payload)``; the payload is a
memoryview into the decompressed chunk (no copy). Chunks may overlap in time: a chunk's
messages wait in a heap until no unread chunk can hold an earlier one, so the order is log
time, ties in file order.

:class:`ChunkedMcap` does the reading. Any inconsistency (a chunk record that is not one, a size that does not match, an unknown
compression) raises :class:`McapChunkError` with what was wrong; the caller words it for the
user.
"""

from __future__ import annotations

import heapq
import struct
from collections.abc import Callable, Collection, Iterator
from pathlib import Path
from typing import Any

from gatsbi_cli.errors import LogError
from gatsbi_cli.logs.backend import Backend, TopicInfo, normalize_type, tidy

#: Decompressed chunks kept between passes over the file, at most this many bytes (the first
#: chunks of a large log; all of a log up to this size).
CACHE_BYTES = 256 * 1024 * 1024

_CHUNK = 0x06
_MESSAGE = 0x05
_U64 = struct.Struct("<Q")
_MSG = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_CHUNK_HEAD = struct.Struct("<BQQQQI")  # opcode, length, start, end, uncompressed size, crc


class McapChunkError(ValueError):
    pass


def _decompress(kind: str, data: bytes, size: int) -> bytes:
    try:
        if kind == "":
            out = data
        elif kind == "zstd":
            import zstandard

            out = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        elif kind == "lz4":
            import lz4.frame

            out = lz4.frame.decompress(data)
        else:
            raise McapChunkError(f"unknown chunk compression {kind!r}")
    except McapChunkError:
        raise
    except Exception as exc:  # zstandard.ZstdError, lz4's RuntimeError: damaged bytes
        raise McapChunkError(f"a {kind} chunk does not decompress ({exc})") from None
    if len(out) != size:
        raise McapChunkError(f"a chunk holds {len(out)} bytes, its header says {size}")
    return out


class ChunkedMcap:
    """The chunks of one MCAP file, from ``summary`` (the ``mcap`` library's ``Summary``)."""

    def __init__(self, path: Path, summary: Any) -> None:
        self.path = path
        self.chunks = sorted(
            summary.chunk_indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset)
        )
        self.channels = {cid: ch.topic for cid, ch in summary.channels.items()}
        self._cache: dict[int, tuple[memoryview, list[tuple[int, int, int, int]]]] = {}
        self._cached = 0

    def channel_ids(self, topics: Collection[str]) -> set[int]:
        return {cid for cid, t in self.channels.items() if t in topics}

    def _records(self, fh: Any, c: Any) -> bytes:
        fh.seek(c.chunk_start_offset)
        raw = fh.read(c.chunk_length)
        if len(raw) != c.chunk_length or len(raw) < _CHUNK_HEAD.size + 4:
            raise McapChunkError(f"the chunk at byte {c.chunk_start_offset} is cut short")
        op, _ln, _s, _e, usize, _crc = _CHUNK_HEAD.unpack_from(raw, 0)
        if op != _CHUNK:
            raise McapChunkError(f"no chunk record at byte {c.chunk_start_offset}")
        o = _CHUNK_HEAD.size
        (n,) = struct.unpack_from("<I", raw, o)
        kind = raw[o + 4 : o + 4 + n].decode()
        o += 4 + n
        (rl,) = _U64.unpack_from(raw, o)
        o += 8
        if o + rl > len(raw):
            raise McapChunkError(f"the chunk at byte {c.chunk_start_offset} is cut short")
        return _decompress(kind, raw[o : o + rl], usize)

    def _chunk(self, fh: Any, c: Any) -> tuple[memoryview, list[tuple[int, int, int, int]]]:
        """A chunk's bytes and its messages ``(channel id, log time, start, end)``, kept for the
        next pass while the kept chunks hold at most :data:`CACHE_BYTES` (a map reads TF and
        poses, then clouds, then fixes: three passes over the same chunks)."""
        key = int(c.chunk_start_offset)
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        buf = memoryview(self._records(fh, c))
        recs = []
        o, end = 0, len(buf)
        while o < end:
            if o + 9 > end:
                raise McapChunkError("a record inside a chunk is cut short")
            op = buf[o]
            (ln,) = _U64.unpack_from(buf, o + 1)
            body = o + 9
            o = body + ln
            if o > end:
                raise McapChunkError("a record inside a chunk is cut short")
            if op == _MESSAGE:
                cid, _seq, t, _pub = _MSG.unpack_from(buf, body)
                recs.append((cid, t, body + _MSG.size, o))
        if self._cached + len(buf) <= CACHE_BYTES:
            self._cache[key] = (buf, recs)
            self._cached += len(buf)
        return buf, recs

    def messages(
        self, channel_ids: set[int], start_ns: int | None = None, stop_ns: int | None = None
    ) -> Iterator[tuple[int, int, memoryview]]:
        """``(channel id, log time ns, payload)`` of the wanted channels, ``start_ns <= t <
        stop_ns``, in log-time order."""
        lo = -1 if start_ns is None else start_ns
        hi = 1 << 64 if stop_ns is None else stop_ns
        todo = [
            c
            for c in self.chunks
            if c.message_end_time >= lo
            and c.message_start_time < hi
            and (not c.message_index_offsets or channel_ids & set(c.message_index_offsets))
        ]
        heap: list[tuple[int, int, int, memoryview]] = []  # (time, file order, channel, bytes)
        order = 0
        i = 0
        with open(self.path, "rb") as fh:
            while i < len(todo) or heap:
                # read chunks until none left could hold a message before the heap's first
                while i < len(todo) and (not heap or todo[i].message_start_time <= heap[0][0]):
                    buf, recs = self._chunk(fh, todo[i])
                    i += 1
                    for cid, t, a, b in recs:
                        if cid in channel_ids and lo <= t < hi:
                            heapq.heappush(heap, (t, order, cid, buf[a:b]))
                            order += 1
                if not heap:  # the last chunks held nothing wanted
                    break
                t, _o, cid, data = heapq.heappop(heap)
                yield cid, t, data


class McapCdrBackend(Backend):
    """A ``.mcap`` with the ros2 profile, CDR messages and a summary that indexes its chunks and
    counts its messages (what ``ros2 bag record`` and the ``mcap`` tools write), read without
    rosbags unless a type needs it.

    Topics, types, counts and times come from the summary; the chunks are read by
    :class:`~gatsbi_cli.logs.mcap_chunks.ChunkedMcap`; TF, poses, clouds and fixes are decoded by
    :mod:`gatsbi_cli.logs.cdr_fast`; any other type (or a message those decoders do not
    recognise) by rosbags with the log's own definitions, opened only then. Other MCAP files are
    read by :class:`~gatsbi_cli.logs.formats.RosbagsBackend`.
    """

    @staticmethod
    def usable(summary: Any) -> bool:
        """Whether ``summary`` indexes every chunk and counts the messages: chunk indexes, and
        statistics that count as many chunks."""
        stats = getattr(summary, "statistics", None)
        n = len(summary.chunk_indexes)
        return n > 0 and stats is not None and int(stats.chunk_count) == n

    def __init__(self, path: Path, summary: Any, fallback: Callable[[], Any]) -> None:
        from gatsbi_cli.logs.cdr_fast import DECODERS

        self.format = "mcap (ros2 profile)"
        self.paths = [path]
        self.chunked = ChunkedMcap(path, summary)
        self._open_fallback = fallback
        self._rosbags: Any = None
        stats = summary.statistics
        counts = stats.channel_message_counts
        self.topics = {}
        self._types: dict[int, str] = {}
        for cid, ch in sorted(summary.channels.items()):
            schema = summary.schemas.get(ch.schema_id)
            mt = normalize_type(schema.name) if schema is not None else "?"
            self._types[cid] = mt
            defined = schema is not None and bool(schema.data)
            n = int(counts.get(cid, 0))
            if ch.topic in self.topics:
                self.topics[ch.topic].count += n
            else:
                self.topics[ch.topic] = TopicInfo(ch.topic, mt, n, mt in DECODERS or defined)
        undefined = [t for t in self.topics.values() if not t.known]
        if undefined:  # no definition in the log: rosbags' typestores decide
            for t in undefined:
                t.known = self._fallback()._store_for(t.msgtype) is not None
        if stats.message_count:
            self.start_ns = int(stats.message_start_time)
            self.end_ns = int(stats.message_end_time) + 1  # exclusive, as rosbags gives it

    def _fallback(self) -> Any:
        """rosbags on the same file, for the types :mod:`cdr_fast` does not decode."""
        if self._rosbags is None:
            self._rosbags = self._open_fallback()
        return self._rosbags

    def messages(
        self, topics: Collection[str], start_ns: int | None = None, stop_ns: int | None = None
    ) -> Iterator[tuple[str, int, object]]:
        from gatsbi_cli.logs.cdr_fast import DECODERS

        ids = self.chunked.channel_ids(topics)
        if not ids:
            return
        for cid in ids:
            mt = self._types[cid]
            if mt not in DECODERS:
                back = self._fallback()
                if back._store_for(mt) is None:
                    raise LogError(
                        f"cannot decode topic {self.chunked.channels[cid]!r}: "
                        f"{back.unknown_reason(mt)}"
                    )
        gen = self.chunked.messages(ids, start_ns, stop_ns)
        while True:
            try:
                cid, t, raw = next(gen)
            except StopIteration:
                return
            except (McapChunkError, OSError, ValueError, struct.error, EOFError) as exc:
                raise LogError(
                    f"cannot read {str(self.paths[0])!r}: {type(exc).__name__}: "
                    f"{tidy(str(exc))} (corrupt or truncated log?)"
                ) from None
            mt = self._types[cid]
            fast = DECODERS.get(mt)
            msg = fast(raw) if fast is not None else None
            if msg is None:
                try:
                    msg = self._fallback()._store_for(mt).deserialize_cdr(bytes(raw), mt)
                except Exception as exc:
                    raise LogError(
                        f"cannot decode a {mt} message on {self.chunked.channels[cid]!r} at log "
                        f"time {t * 1e-9:.3f}: {type(exc).__name__}: {tidy(str(exc))}"
                    ) from None
            yield self.chunked.channels[cid], int(t), msg

    def close(self) -> None:
        if self._rosbags is not None:
            self._rosbags.close()
            self._rosbags = None
