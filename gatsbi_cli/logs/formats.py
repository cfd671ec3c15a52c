"""Log formats: an explicit registry from suffix / directory contents to a reader backend.

Two backends share one small interface (:class:`Backend`): topics with type and count from
the log's own index/summary, and a stream of decoded messages ``(topic, log_time_ns, msg)``.

- :class:`RosbagsBackend` (rosbags ``AnyReader``): ROS1 ``.bag`` (one or several split bags),
  ROS2 bag directories (``metadata.yaml`` + ``.db3``/``.mcap``), bare ``.db3``, bare ``.mcap``
  with the ``ros2`` profile. Logs without embedded message definitions fall back to rosbags'
  typestores (ROS1 noetic; ROS2 humble, then jazzy); types still unknown are named on use.
- :class:`McapRos1Backend` (``mcap`` + ``mcap-ros1-support``): plain ``.mcap`` with the ``ros1``
  profile, which rosbags refuses.
"""

from __future__ import annotations

import os
import re
import struct
from collections.abc import Callable, Collection, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gatsbi_cli.errors import LogError
from gatsbi_cli.logs.backend import MCAP_MAGIC, Backend, TopicInfo, normalize_type
from gatsbi_cli.logs.backend import tidy as _tidy

if TYPE_CHECKING:
    from rosbags.interfaces.typing import Typesdict
    from rosbags.typesys.store import Typestore

ROSBAG1_MAGIC = b"#ROSBAG V2.0\n"
SQLITE_MAGIC = b"SQLite format 3\x00"
TFMESSAGE = "tf2_msgs/msg/TFMessage"


def ros1_fallback_store() -> Typestore:
    """rosbags' ROS1 noetic typestore plus ``tf2_msgs/msg/TFMessage``, which it lacks."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    store.register(get_typestore(Stores.ROS1_NOETIC).fielddefs)
    store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TFMESSAGE))
    return store


def _read_magic(path: Path, n: int) -> bytes:
    try:
        with open(path, "rb") as f:
            return f.read(n)
    except OSError as exc:
        raise LogError(f"cannot read log {str(path)!r}: {exc.strerror}") from None


def _check_file(path: Path, magic: bytes, kind: str) -> None:
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise LogError(f"cannot read log {str(path)!r}: {exc.strerror}") from None
    if size == 0:
        raise LogError(f"log {str(path)!r} is empty (0 bytes); expected a {kind}")
    head = _read_magic(path, len(magic))
    if head != magic:
        raise LogError(
            f"log {str(path)!r} is not a {kind}: it starts with {head[:16]!r}, expected {magic!r}"
        )


class RosbagsBackend(Backend):
    """rosbags ``AnyReader`` over ROS1 bags or one ROS2 bag (directory, ``.db3`` or ``.mcap``)."""

    def __init__(self, paths: Sequence[Path], fmt: str, ros1: bool) -> None:
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.typesys import Stores

        self.format = fmt
        self.paths = list(paths)
        self.ros1 = ros1
        stores = [Stores.ROS1_NOETIC] if ros1 else [Stores.ROS2_HUMBLE, Stores.ROS2_JAZZY]
        self._fallbacks: list[Typestore] | None = None
        self._fallback_stores = stores
        self.fallback_names = [s.value for s in stores]
        try:
            store = _LazyStore(self)  # AnyReader reads only .fielddefs of it
            self.reader = AnyReader(self.paths, default_typestore=store)  # type: ignore[arg-type]
            self.reader.open()
        except (AnyReaderError, FileNotFoundError) as exc:
            raise LogError(f"cannot open {fmt} {self._label()!r}: {_explain(exc, ros1)}") from None
        except Exception as exc:  # rosbags raises assorted errors on corrupt files
            raise LogError(
                f"cannot open {fmt} {self._label()!r}: {type(exc).__name__}: {_tidy(str(exc))} "
                "(corrupt or truncated?)"
            ) from None
        self.embedded = any(c.msgdef.data for c in self.reader.connections)
        self._stores: dict[str, Any] = {}
        self.topics = {}
        for c in self.reader.connections:
            mt = normalize_type(c.msgtype)
            known = self._store_for(mt) is not None
            if c.topic in self.topics:
                self.topics[c.topic].count += int(c.msgcount)
            else:
                self.topics[c.topic] = TopicInfo(c.topic, mt, int(c.msgcount), known)
        if self.reader.connections:
            self.start_ns = int(self.reader.start_time)
            self.end_ns = int(self.reader.end_time)

    @property
    def fallbacks(self) -> list[Typestore]:
        """rosbags' typestores for types the log does not define, built on first need (~1 s)."""
        if self._fallbacks is None:
            from rosbags.typesys import get_typestore

            self._fallbacks = (
                [ros1_fallback_store()]
                if self.ros1
                else [get_typestore(s) for s in self._fallback_stores]
            )
        return self._fallbacks

    def _label(self) -> str:
        return (
            str(self.paths[0])
            if len(self.paths) == 1
            else f"{self.paths[0]} (+{len(self.paths) - 1})"
        )

    def _store_for(self, msgtype: str) -> Any:
        if msgtype in self._stores:
            return self._stores[msgtype]
        store = None
        if msgtype in self.reader.typestore.fielddefs:
            store = self.reader.typestore
        else:
            store = next((s for s in self.fallbacks if msgtype in s.fielddefs), None)
        self._stores[msgtype] = store
        return store

    def unknown_reason(self, msgtype: str) -> str:
        """Why messages of ``msgtype`` cannot be decoded (for ``gatsbi info``)."""
        where = (
            "the log's embedded definitions" if self.embedded else "the log (it has no definitions)"
        )
        return (
            f"message type {msgtype!r} is unknown: not in {where} nor in the rosbags typestores "
            f"{', '.join(self.fallback_names)}"
        )

    def messages(
        self, topics: Collection[str], start_ns: int | None = None, stop_ns: int | None = None
    ) -> Iterator[tuple[str, int, object]]:
        """``(topic, log time ns, decoded message)`` in log-time order, optionally within ``start_ns``..``stop_ns``."""
        conns = [c for c in self.reader.connections if c.topic in topics]
        if not conns:
            return
        for c in conns:
            if self._store_for(normalize_type(c.msgtype)) is None:
                raise LogError(
                    f"cannot decode topic {c.topic!r}: {self.unknown_reason(normalize_type(c.msgtype))}"
                )
        gen = self.reader.messages(connections=conns, start=start_ns, stop=stop_ns)
        while True:
            try:
                item = next(gen)
            except StopIteration:
                return
            except Exception as exc:
                raise LogError(
                    f"cannot read {self._label()!r}: {type(exc).__name__}: {_tidy(str(exc))} "
                    "(corrupt or truncated log?)"
                ) from None
            conn, t, raw = item
            mt = normalize_type(conn.msgtype)
            store = self._store_for(mt)
            try:
                msg = (
                    store.deserialize_ros1(raw, mt) if self.ros1 else store.deserialize_cdr(raw, mt)
                )
            except Exception as exc:
                raise LogError(
                    f"cannot decode a {conn.msgtype} message on {conn.topic!r} at log time "
                    f"{t * 1e-9:.3f}: {type(exc).__name__}: {_tidy(str(exc))}"
                ) from None
            yield conn.topic, int(t), msg

    def close(self) -> None:
        """Release the open files."""
        if getattr(self, "reader", None) is not None and self.reader.stack is not None:
            self.reader.close()


class _LazyStore:
    """The default typestore handed to ``AnyReader``: it only reads ``fielddefs``, and only
    for a log without embedded definitions, so the store is built then, not on every open."""

    def __init__(self, backend: RosbagsBackend) -> None:
        self._backend = backend

    @property
    def fielddefs(self) -> Typesdict:
        return self._backend.fallbacks[0].fielddefs


def _explain(exc: BaseException, ros1: bool) -> str:
    parts: list[str] = []
    for a in exc.args or (str(exc),):
        parts.extend(str(x) for x in a) if isinstance(a, tuple) else parts.append(str(a))
    text = re.sub(r"\('([^']*)',\)", r"\1", _tidy(" ".join(parts))).rstrip(".")
    low = text.lower()
    if "missing" in low:
        pass
    elif ros1:
        text += " (the file is truncated or corrupt; `rosbag reindex` repairs a ROS1 bag cut off while recording)"
    elif "metadata" in low or "yaml" in low:
        text += " (metadata.yaml is damaged; `ros2 bag reindex` rebuilds it)"
    else:
        text += " (the file is truncated or corrupt)"
    return text


class McapRos1Backend(Backend):
    """Plain ``.mcap`` with the ``ros1`` profile, decoded by ``mcap_ros1.decoder``."""

    def __init__(self, path: Path) -> None:
        from mcap.exceptions import McapError
        from mcap.reader import make_reader
        from mcap_ros1.decoder import DecoderFactory

        self.format = "mcap (ros1 profile)"
        self.paths = [path]
        self._file = open(path, "rb")  # noqa: SIM115 - kept open until close()
        self._factory: Callable[[], Any] = DecoderFactory
        try:
            self.reader = make_reader(self._file, decoder_factories=[DecoderFactory()])
            summary = self.reader.get_summary()
        except (McapError, EOFError, ValueError, OSError) as exc:
            self._file.close()
            raise LogError(
                f"cannot open mcap {str(path)!r}: {type(exc).__name__}: {_tidy(str(exc))} "
                "(truncated file?)"
            ) from None
        if summary is None:
            self._file.close()
            raise LogError(
                f"mcap {str(path)!r} has no summary section (truncated, or written without "
                "one); re-write it with `mcap recover`"
            )
        self.topics = {}
        counts = summary.statistics.channel_message_counts if summary.statistics else {}
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            mt = normalize_type(schema.name) if schema is not None else "?"
            known = (
                ch.message_encoding == "ros1"
                and schema is not None
                and schema.encoding == "ros1msg"
            )
            n = int(counts.get(cid, 0))
            if ch.topic in self.topics:
                self.topics[ch.topic].count += n
            else:
                self.topics[ch.topic] = TopicInfo(ch.topic, mt, n, known)
        if summary.statistics is not None and summary.statistics.message_count:
            self.start_ns = int(summary.statistics.message_start_time)
            self.end_ns = int(summary.statistics.message_end_time)

    def messages(
        self, topics: Collection[str], start_ns: int | None = None, stop_ns: int | None = None
    ) -> Iterator[tuple[str, int, object]]:
        """``(topic, log time ns, decoded message)`` in log-time order, optionally within ``start_ns``..``stop_ns``."""
        wanted = [t for t in topics if t in self.topics]
        if not wanted:
            return
        for t in wanted:
            if not self.topics[t].known:
                raise LogError(
                    f"cannot decode topic {t!r}: type {self.topics[t].msgtype!r} has no ros1msg "
                    "schema in this mcap"
                )
        gen = self.reader.iter_decoded_messages(
            topics=wanted, start_time=start_ns, end_time=stop_ns, log_time_order=True
        )
        while True:
            try:
                _schema, channel, message, decoded = next(gen)
            except StopIteration:
                return
            except Exception as exc:
                raise LogError(
                    f"cannot read mcap {str(self.paths[0])!r}: {type(exc).__name__}: "
                    f"{_tidy(str(exc))} (corrupt or truncated?)"
                ) from None
            yield channel.topic, int(message.log_time), decoded

    def close(self) -> None:
        """Release the open files."""
        if not self._file.closed:
            self._file.close()


def _mcap_profile(path: Path) -> tuple[str, set[str], Any]:
    """(header profile, channel message encodings, the readable summary or None) of an mcap
    file."""
    from gatsbi_cli.logs.mcap_chunks import read_summary

    quick = read_summary(path)  # a well-formed file: without importing the mcap library
    if quick is not None:
        profile, found = quick
        return profile, {c.message_encoding for c in found.channels.values()}, found
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            profile = reader.get_header().profile
            try:
                summary = reader.get_summary()
            except (McapError, EOFError, ValueError, OSError, struct.error):
                summary = None
    except (McapError, EOFError, ValueError, OSError, struct.error) as exc:
        raise LogError(
            f"cannot open mcap {str(path)!r}: {type(exc).__name__}: {_tidy(str(exc))} (truncated file?)"
        ) from None
    if summary is None:
        return profile, set(), None
    return profile, {c.message_encoding for c in summary.channels.values()}, summary


class McapStreamBackend(Backend):
    """An MCAP without a readable summary (a recording cut short, or written without one).

    Read sequentially with ``mcap``'s stream reader; ros1 messages are decoded by
    ``mcap_ros1``, CDR by ``mcap_ros2``. A file that ends inside a record is described up to
    there (with a warning), but reading past that point raises LogError.
    """

    def __init__(self, path: Path, profile: str) -> None:
        from mcap_ros1.decoder import DecoderFactory as Ros1Factory
        from mcap_ros2.decoder import DecoderFactory as Ros2Factory

        self.format = f"mcap ({profile or 'no'} profile, no summary)"
        self.paths = [path]
        self.warnings = []
        self._factories = [Ros1Factory(), Ros2Factory()]
        self._schemas: dict[int, Any] = {}
        self._channels: dict[int, Any] = {}
        self._decoders: dict[int, Any] = {}
        self.truncated: str | None = None
        self.summary_damaged: str | None = None
        counts: dict[int, int] = {}
        lo = hi = None
        for rec in self._records():
            cid = rec.channel_id
            counts[cid] = counts.get(cid, 0) + 1
            lo = rec.log_time if lo is None else min(lo, rec.log_time)
            hi = rec.log_time if hi is None else max(hi, rec.log_time)
        encodings = {c.message_encoding for c in self._channels.values()}
        if not encodings <= {"ros1", "cdr"}:
            raise LogError(
                f"mcap {str(path)!r} has profile {profile!r} with message encodings "
                f"{sorted(encodings)!r}; gatsbi reads the 'ros1' and 'ros2' profiles"
            )
        self.topics = {}
        for cid, ch in self._channels.items():
            schema = self._schemas.get(ch.schema_id)
            mt = normalize_type(schema.name) if schema is not None else "?"
            known = self._decoder(cid) is not None
            if ch.topic in self.topics:
                self.topics[ch.topic].count += counts.get(cid, 0)
            else:
                self.topics[ch.topic] = TopicInfo(ch.topic, mt, counts.get(cid, 0), known)
        self.start_ns, self.end_ns = int(lo or 0), int(hi or 0)
        if self.summary_damaged:
            self.warnings.append(
                f"mcap {str(path)!r}: the data section is complete but the summary after it is "
                f"damaged ({self.summary_damaged}); read sequentially"
            )
        if self.truncated:
            n = sum(counts.values())
            self.warnings.append(
                f"mcap {str(path)!r} is truncated ({self.truncated}) after {n} complete messages; "
                "commands that read it all will refuse it (`mcap recover` salvages the rest)"
            )

    def _records(self) -> Iterator[Any]:
        """Message records in file order; schemas and channels are collected on the way."""
        from mcap.records import Channel, DataEnd, Message, Schema
        from mcap.stream_reader import StreamReader

        with open(self.paths[0], "rb") as f:
            reader = StreamReader(f, record_size_limit=1 << 32)
            records = reader.records
            data_end = False
            while True:
                try:
                    rec = next(records)
                except StopIteration:
                    return
                except Exception as exc:  # any decoding failure past this point means truncation
                    if not data_end:
                        self.truncated = f"{type(exc).__name__} at byte {f.tell()}"
                    elif self.summary_damaged is None:
                        self.summary_damaged = f"{type(exc).__name__} at byte {f.tell()}"
                    return
                if isinstance(rec, DataEnd):
                    data_end = True
                elif isinstance(rec, Schema):
                    self._schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    self._channels[rec.id] = rec
                elif isinstance(rec, Message):
                    yield rec

    def _decoder(self, cid: int) -> Any:
        if cid not in self._decoders:
            ch = self._channels[cid]
            schema = self._schemas.get(ch.schema_id)
            dec = None
            for factory in self._factories:
                try:
                    dec = factory.decoder_for(ch.message_encoding, schema)
                except Exception:  # a schema the decoder cannot parse: the type is unknown
                    dec = None
                if dec is not None:
                    break
            self._decoders[cid] = dec
        return self._decoders[cid]

    def messages(
        self, topics: Collection[str], start_ns: int | None = None, stop_ns: int | None = None
    ) -> Iterator[tuple[str, int, object]]:
        """``(topic, log time ns, decoded message)`` in log-time order, optionally within ``start_ns``..``stop_ns``."""
        wanted = {t for t in topics if t in self.topics}
        if not wanted:
            return
        for t in wanted:
            if not self.topics[t].known:
                raise LogError(
                    f"cannot decode topic {t!r}: type {self.topics[t].msgtype!r} has no usable schema"
                )
        for rec in self._records():
            ch = self._channels[rec.channel_id]
            if ch.topic not in wanted:
                continue
            if (start_ns is not None and rec.log_time < start_ns) or (
                stop_ns is not None and rec.log_time >= stop_ns
            ):
                continue
            try:
                msg = self._decoder(rec.channel_id)(rec.data)
            except Exception as exc:
                raise LogError(
                    f"cannot decode a message on {ch.topic!r} at log time {rec.log_time * 1e-9:.3f}: "
                    f"{type(exc).__name__}: {_tidy(str(exc))}"
                ) from None
            yield ch.topic, int(rec.log_time), msg
        if self.truncated:
            raise LogError(
                f"mcap {str(self.paths[0])!r} is truncated ({self.truncated}); re-write it with "
                "`mcap recover` to read what it holds"
            )


def _open_bag(path: Path) -> Backend:
    _check_file(path, ROSBAG1_MAGIC, "ROS1 bag")
    return RosbagsBackend([path], "ros1 bag", ros1=True)


def _open_db3(path: Path) -> Backend:
    _check_file(path, SQLITE_MAGIC, "ROS2 sqlite3 bag (.db3)")
    return RosbagsBackend([path], "ros2 bag (sqlite3 file)", ros1=False)


def _open_mcap(path: Path) -> Backend:
    _check_file(path, MCAP_MAGIC, "MCAP file")
    profile, encodings, summary = _mcap_profile(path)
    if summary is None:
        return McapStreamBackend(path, profile)
    if profile == "ros1" or (not profile and encodings == {"ros1"}):
        return McapRos1Backend(path)
    if profile == "ros2" or (not profile and encodings <= {"cdr"}):
        from gatsbi_cli.logs.mcap_chunks import McapCdrBackend

        if encodings == {"cdr"} and McapCdrBackend.usable(summary):
            # rosbags on the same file, for any message type without a direct decoder
            return McapCdrBackend(
                path, summary, lambda: RosbagsBackend([path], "mcap (ros2 profile)", ros1=False)
            )
        return RosbagsBackend([path], "mcap (ros2 profile)", ros1=False)
    raise LogError(
        f"mcap {str(path)!r} has profile {profile!r} with message encodings {sorted(encodings)!r}; "
        "gatsbi reads the 'ros1' and 'ros2' profiles"
    )


def _open_dir(path: Path) -> Backend:
    if (path / "metadata.yaml").is_file():
        storage = sorted({p.suffix for p in path.iterdir() if p.suffix in (".db3", ".mcap")})
        kind = "+".join(s.lstrip(".") for s in storage)
        fmt = f"ros2 bag directory ({kind})" if kind else "ros2 bag directory"
        return RosbagsBackend([path], fmt, ros1=False)
    bags = sorted(p for p in path.iterdir() if p.suffix == ".bag" and p.is_file())
    if bags:
        return open_split_bags(bags)
    raise LogError(
        f"directory {str(path)!r} is neither a ROS2 bag (no metadata.yaml) nor a folder of ROS1 "
        ".bag files"
    )


def open_split_bags(paths: Sequence[Path]) -> Backend:
    """Several ROS1 bags of one recording (split with ``rosbag record --split``), read as one."""
    for p in paths:
        if p.suffix != ".bag":
            raise LogError(
                f"several logs given, but {str(p)!r} is not a ROS1 .bag; only split ROS1 bags "
                "can be read together"
            )
        _check_file(p, ROSBAG1_MAGIC, "ROS1 bag")
    fmt = "ros1 bag" if len(paths) == 1 else f"ros1 bag ({len(paths)} split files)"
    return RosbagsBackend(list(paths), fmt, ros1=True)


# Exact suffix -> opener. Directories are told apart by their contents (see _open_dir).
REGISTRY: dict[str, Callable[[Path], Backend]] = {
    "dir": _open_dir,
    ".bag": _open_bag,
    ".db3": _open_db3,
    ".mcap": _open_mcap,
}


def open_backend(path: str | os.PathLike[str] | Sequence[str | os.PathLike[str]]) -> Backend:
    """Pick and open the backend for ``path`` (a file, a directory, or a list of split bags)."""
    if isinstance(path, (list, tuple)):
        paths = [Path(p) for p in path]
        if not paths:
            raise LogError("no log given")
        if len(paths) > 1:
            for p in paths:
                if not p.exists():
                    raise LogError(f"log {str(p)!r} does not exist")
            return open_split_bags(paths)
        p = paths[0]
    else:
        p = Path(path)  # type: ignore[arg-type]
    if not p.exists():
        raise LogError(f"log {str(p)!r} does not exist")
    key = "dir" if p.is_dir() else p.suffix
    opener = REGISTRY.get(key)
    if opener is None and p.name.endswith(".bag.active"):
        raise LogError(
            f"log {str(p)!r} is an unfinished ROS1 recording (.bag.active, no index); run "
            "`rosbag reindex` on it and rename it to .bag"
        )
    if opener is None:
        raise LogError(
            f"log {str(p)!r} has unknown suffix {p.suffix!r}; gatsbi reads ROS1 .bag, ROS2 bag "
            "directories, .db3 and .mcap files"
        )
    return opener(p)
