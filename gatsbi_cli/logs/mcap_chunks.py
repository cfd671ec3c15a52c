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

import struct
from collections.abc import Callable, Collection, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.ckernels import c_extension
from gatsbi_cli.errors import LogError
from gatsbi_cli.logs.backend import MCAP_MAGIC, Backend, TopicInfo, normalize_type, tidy
from gatsbi_cli.logs.cdr_fast import DECODERS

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


def _decompress(kind: str, data: bytes | memoryview, size: int) -> bytes:
    """The decompressed records of a chunk (``size`` bytes), always a new object (``data`` is a
    view of the reader's reused buffer)."""
    try:
        if kind == "":
            out = bytes(data)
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
        self._cache: dict[int, tuple[memoryview, Records]] = {}
        self._cached = 0
        self._scratch = bytearray(0)

    def channel_ids(self, topics: Collection[str]) -> set[int]:
        return {cid for cid, t in self.channels.items() if t in topics}

    def _records(self, fh: Any, c: Any) -> bytes:
        """A chunk's decompressed records. Its compressed bytes are read into one reused
        buffer (they are not kept), so only the decompressed ones take fresh memory."""
        fh.seek(c.chunk_start_offset)
        if len(self._scratch) < c.chunk_length:
            self._scratch = bytearray(c.chunk_length)
        raw = memoryview(self._scratch)[: c.chunk_length]
        got = fh.readinto(raw)
        if got != c.chunk_length or got < _CHUNK_HEAD.size + 4:
            raise McapChunkError(f"the chunk at byte {c.chunk_start_offset} is cut short")
        op, _ln, _s, _e, usize, _crc = _CHUNK_HEAD.unpack_from(raw, 0)
        if op != _CHUNK:
            raise McapChunkError(f"no chunk record at byte {c.chunk_start_offset}")
        o = _CHUNK_HEAD.size
        (n,) = struct.unpack_from("<I", raw, o)
        if o + 4 + n + 8 > len(raw):
            raise McapChunkError(f"the chunk at byte {c.chunk_start_offset} is cut short")
        kind = bytes(raw[o + 4 : o + 4 + n]).decode(errors="replace")
        o += 4 + n
        (rl,) = _U64.unpack_from(raw, o)
        o += 8
        if o + rl > len(raw):
            raise McapChunkError(f"the chunk at byte {c.chunk_start_offset} is cut short")
        # an uncompressed chunk is copied out of the reused buffer
        return _decompress(kind, raw[o : o + rl], usize)

    def _chunk(self, fh: Any, c: Any) -> tuple[memoryview, Records]:
        """A chunk's bytes and its messages (:data:`Records`: channel id, start, end; log
        times), kept for the next pass while the kept chunks hold at most :data:`CACHE_BYTES` (a
        map reads TF and poses, then clouds, then fixes: three passes over the same chunks)."""
        key = int(c.chunk_start_offset)
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        buf = memoryview(self._records(fh, c))
        recs = _walk(buf)
        if self._cached + len(buf) <= CACHE_BYTES:
            self._cache[key] = (buf, recs)
            self._cached += len(buf)
        return buf, recs

    def messages(
        self, channel_ids: set[int], start_ns: int | None = None, stop_ns: int | None = None
    ) -> Iterator[tuple[int, int, memoryview]]:
        """``(channel id, log time ns, payload)`` of the wanted channels, ``start_ns <= t <
        stop_ns``, in log-time order."""
        for cids, times, payloads in self.batches(channel_ids, start_ns, stop_ns):
            yield from zip(cids, times, payloads, strict=True)

    def batches(
        self, channel_ids: set[int], start_ns: int | None = None, stop_ns: int | None = None
    ) -> Iterator[tuple[list[int], list[int], list[memoryview]]]:
        """:meth:`messages` a run at a time: (channel ids, log times, payloads).

        Chunks are read in index order until none left could hold a message before the first
        one waiting; the waiting messages up to the next chunk's start are then given in
        (time, file order) order: a heap's order, kept in arrays."""
        lo = -1 if start_ns is None else start_ns
        hi = 1 << 64 if stop_ns is None else stop_ns
        todo = [
            c
            for c in self.chunks
            if c.message_end_time >= lo
            and c.message_start_time < hi
            and (not c.message_index_offsets or channel_ids & set(c.message_index_offsets))
        ]
        ids = sorted(channel_ids)
        bufs: dict[int, memoryview] = {}  # the chunks of waiting messages
        chunk_no = 0
        # waiting messages, in (time, file order) order: times, (channel, start, end, chunk)
        wt = np.zeros(0, dtype=np.uint64)
        wr = np.zeros((0, 4), dtype=np.int64)
        i = 0
        with open(self.path, "rb") as fh:
            while i < len(todo) or wt.size:
                # read chunks until none left could hold a message before the first waiting
                new_t, new_r = [wt], [wr]
                first = int(wt[0]) if wt.size else None
                while i < len(todo) and (first is None or todo[i].message_start_time <= first):
                    buf, (recs, times) = self._chunk(fh, todo[i])
                    i += 1
                    keep = np.isin(recs[:, 0], ids)
                    if lo > 0:
                        keep &= times >= np.uint64(min(lo, (1 << 64) - 1))
                    if hi <= 0:
                        keep[:] = False
                    elif hi < 1 << 64:
                        keep &= times < np.uint64(hi)
                    if not keep.any():
                        continue
                    r = np.empty((int(keep.sum()), 4), dtype=np.int64)
                    r[:, :3] = recs[keep]
                    r[:, 3] = chunk_no
                    bufs[chunk_no] = buf
                    chunk_no += 1
                    new_t.append(times[keep])
                    new_r.append(r)
                    t_min = int(new_t[-1].min())
                    first = t_min if first is None else min(first, t_min)
                if len(new_t) > 1:
                    wt = np.concatenate(new_t)
                    wr = np.concatenate(new_r)
                    order = np.argsort(wt, kind="stable")
                    wt, wr = wt[order], wr[order]
                if not wt.size:  # the last chunks held nothing wanted
                    break
                if i < len(todo):  # up to the next chunk's start; at least the first
                    n = int(np.searchsorted(wt, np.uint64(todo[i].message_start_time), "left"))
                    n = max(n, 1)
                else:
                    n = wt.size
                run = wr[:n].tolist()
                yield [r[0] for r in run], wt[:n].tolist(), [bufs[k][a:b] for _, a, b, k in run]
                wt, wr = wt[n:], wr[n:]
                live = set(wr[:, 3].tolist())
                for k in [k for k in bufs if k not in live]:
                    del bufs[k]


#: A chunk's message records: (channel id, payload start, payload end) (K, 3) int64 and the
#: log times (K,) uint64, in file order.
Records = tuple[NDArray[np.int64], NDArray[np.uint64]]


def _walk(buf: memoryview) -> Records:
    """The message records of a decompressed chunk (in C where ``logs._clogs`` is built)."""
    ck = c_extension("logs._clogs")
    if ck is not None:
        cap = len(buf) // (9 + _MSG.size) + 1
        recs = np.empty((cap, 3), dtype=np.int64)
        times = np.empty(cap, dtype=np.uint64)
        n = ck.mcap_records(buf, recs, times)
        if n == -1:
            raise McapChunkError("a record inside a chunk is cut short")
        if n >= 0:
            return recs[:n], times[:n]
    out: list[tuple[int, int, int]] = []
    tl: list[int] = []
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
            out.append((cid, body + _MSG.size, o))
            tl.append(t)
    return np.array(out, dtype=np.int64).reshape(-1, 3), np.array(tl, dtype=np.uint64)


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
        self,
        topics: Collection[str],
        start_ns: int | None = None,
        stop_ns: int | None = None,
        raw: bool = False,
    ) -> Iterator[Any]:
        """:meth:`Backend.messages`; with ``raw``, undecoded and a run at a time: ``(topics,
        log times ns, CDR payloads, types)`` lists (see :meth:`raw_batches`)."""
        if raw:
            yield from self.raw_batches(topics, start_ns, stop_ns)
            return
        for topic, t, payload, mt in self.raw_messages(topics, start_ns, stop_ns):
            yield topic, t, self.decode(mt, topic, t, payload)

    def raw_messages(
        self, topics: Collection[str], start_ns: int | None = None, stop_ns: int | None = None
    ) -> Iterator[tuple[str, int, memoryview, str]]:
        """:meth:`messages` undecoded: ``(topic, log time ns, CDR payload, type)``; decode each
        with :meth:`decode` (or several at once, :func:`gatsbi_cli.logs.cdr_fast.decode_rows`)."""
        for names, times, payloads, types in self.raw_batches(topics, start_ns, stop_ns):
            yield from zip(names, times, payloads, types, strict=True)

    def raw_batches(
        self, topics: Collection[str], start_ns: int | None = None, stop_ns: int | None = None
    ) -> Iterator[tuple[list[str], list[int], list[memoryview], list[str]]]:
        """:meth:`raw_messages` a run of messages at a time: (topics, log times, payloads,
        types), each a list in log-time order."""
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
        gen = self.chunked.batches(ids, start_ns, stop_ns)
        names, types = self.chunked.channels, self._types
        while True:
            try:
                cids, times, payloads = next(gen)
            except StopIteration:
                return
            except (McapChunkError, OSError, ValueError, struct.error, EOFError) as exc:
                raise LogError(
                    f"cannot read {str(self.paths[0])!r}: {type(exc).__name__}: "
                    f"{tidy(str(exc))} (corrupt or truncated log?)"
                ) from None
            yield [names[c] for c in cids], times, payloads, [types[c] for c in cids]

    def decode(self, mt: str, topic: str, t: int, raw: bytes | memoryview) -> object:
        """One payload of :meth:`raw_messages` (type ``mt``, on ``topic`` at log time ``t``)
        decoded; LogError when it cannot be."""
        fast = DECODERS.get(mt)
        msg = fast(raw) if fast is not None else None
        if msg is None:
            try:
                msg = self._fallback()._store_for(mt).deserialize_cdr(bytes(raw), mt)
            except Exception as exc:
                raise LogError(
                    f"cannot decode a {mt} message on {topic!r} at log "
                    f"time {t * 1e-9:.3f}: {type(exc).__name__}: {tidy(str(exc))}"
                ) from None
        return msg

    def close(self) -> None:
        if self._rosbags is not None:
            self._rosbags.close()
            self._rosbags = None


# -- the summary, without the mcap library's import (tens of ms on every command) ------------------
_REC = struct.Struct("<BQ")
_FOOTER = struct.Struct("<QQI")


class Record:
    """One summary record: the fields ``mcap.records`` gives the same record, as attributes."""

    def __init__(self, **kw: Any) -> None:
        self.__dict__.update(kw)

    def __getattr__(self, name: str) -> Any:  # the fields are set per record kind
        raise AttributeError(name)


class Summary:
    """``mcap.summary.Summary``'s parts a reader of this module uses."""

    def __init__(self) -> None:
        self.statistics: Record | None = None
        self.schemas: dict[int, Record] = {}
        self.channels: dict[int, Record] = {}
        self.chunk_indexes: list[Record] = []


class _Body:
    """Little-endian fields of one record body; ValueError past its end."""

    def __init__(self, b: bytes, o: int, end: int) -> None:
        self.b, self.o, self.end = b, o, end

    def take(self, fmt: struct.Struct) -> tuple[Any, ...]:
        if self.o + fmt.size > self.end:
            raise ValueError("record cut short")
        v = fmt.unpack_from(self.b, self.o)
        self.o += fmt.size
        return v

    def raw(self) -> bytes:
        (n,) = self.take(_U32)
        if self.o + n > self.end:
            raise ValueError("record cut short")
        self.o += n
        return self.b[self.o - n : self.o]

    def text(self) -> str:
        return str(self.raw(), "utf-8")

    def pairs(self, fmt: struct.Struct) -> dict[int, int]:
        (n,) = self.take(_U32)
        stop = self.o + n
        out: dict[int, int] = {}
        while self.o < stop:
            k, v = self.take(fmt)
            out[k] = v
        if self.o != stop:
            raise ValueError("map cut short")
        return out


_U32 = struct.Struct("<I")
_U16 = struct.Struct("<H")
_ID_U64 = struct.Struct("<HQ")
_SCHEMA_ID = struct.Struct("<HH")
_CHUNK_INDEX = struct.Struct("<QQQQ")
_STATS = struct.Struct("<QHIIIIQQ")


def _summary_record(op: int, r: _Body, out: Summary) -> None:
    if op == 0x03:  # Schema
        (sid,) = r.take(_U16)
        name, encoding, data = r.text(), r.text(), r.raw()
        out.schemas[sid] = Record(id=sid, name=name, encoding=encoding, data=data)
    elif op == 0x04:  # Channel
        cid, schema = r.take(_SCHEMA_ID)
        topic, enc = r.text(), r.text()
        (n,) = r.take(_U32)
        stop, meta = r.o + n, {}
        while r.o < stop:
            k = r.text()
            meta[k] = r.text()
        if r.o != stop:
            raise ValueError("map cut short")
        out.channels[cid] = Record(
            id=cid, topic=topic, message_encoding=enc, metadata=meta, schema_id=schema
        )
    elif op == 0x08:  # Chunk Index
        start, end, offset, length = r.take(_CHUNK_INDEX)
        offsets = r.pairs(_ID_U64)
        (index_length,) = r.take(_U64)
        compression = r.text()
        compressed, uncompressed = r.take(_U64) + r.take(_U64)
        out.chunk_indexes.append(
            Record(
                message_start_time=start,
                message_end_time=end,
                chunk_start_offset=offset,
                chunk_length=length,
                message_index_offsets=offsets,
                message_index_length=index_length,
                compression=compression,
                compressed_size=compressed,
                uncompressed_size=uncompressed,
            )
        )
    elif op == 0x0B:  # Statistics
        f = r.take(_STATS)
        out.statistics = Record(
            message_count=f[0],
            schema_count=f[1],
            channel_count=f[2],
            attachment_count=f[3],
            metadata_count=f[4],
            chunk_count=f[5],
            message_start_time=f[6],
            message_end_time=f[7],
            channel_message_counts=r.pairs(_ID_U64),
        )


def read_summary(path: Path) -> tuple[str, Summary] | None:
    """(header profile, summary) of a well-formed MCAP with a summary section, read with
    :mod:`struct`: the records the ``mcap`` library's ``get_header`` and ``get_summary`` give
    (schemas, channels, chunk indexes, statistics). None for anything else (no summary, a
    record that does not parse exactly, a size past the library's limit): the caller then asks
    the library, which says what is wrong."""
    limit = 4 * 2**30
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
            size = fh.seek(0, 2)
            if len(head) < 8 + 9 or head[:8] != MCAP_MAGIC or size < 8 + 9 + 20 + 8:
                return None
            op, ln = _REC.unpack_from(head, 8)
            if op != 0x01 or ln > limit:
                return None
            if 17 + ln > len(head):
                fh.seek(17)
                hb = fh.read(ln)
            else:
                hb = head[17 : 17 + ln]
            if len(hb) != ln:
                return None
            profile = _Body(hb, 0, ln).text()
            fh.seek(size - 8 - 9 - 20)
            tail = fh.read(8 + 9 + 20)
            op, ln = _REC.unpack_from(tail, 0)
            if op != 0x02 or ln != 20 or tail[-8:] != MCAP_MAGIC:
                return None
            start, _offsets, _crc = _FOOTER.unpack_from(tail, 9)
            if start == 0 or start >= size - 8 - 9 - 20:
                return None
            fh.seek(start)
            b = fh.read(size - 8 - start)
    except (OSError, ValueError, struct.error):
        return None
    out = Summary()
    o = 0
    try:
        while True:
            if o + 9 > len(b):
                return None
            op, ln = _REC.unpack_from(b, o)
            body = o + 9
            if ln > limit or body + ln > len(b):
                return None
            if op == 0x02:  # the footer: the summary ends here
                return (profile, out) if body + ln == len(b) else None
            r = _Body(b, body, body + ln)
            _summary_record(op, r, out)
            o = body + ln
    except (ValueError, struct.error):  # UnicodeDecodeError is a ValueError
        return None
