"""Reading shearbox MCAP logs with the official ``mcap`` reader.

The layouts decoded here are the ones of ``src/io/log/encode.rs`` (``STATE_LAYOUT``,
``COLLISION_LAYOUT``) and ``src/io/log/writer.rs`` (``/observables`` JSON, the ``shearbox`` and
``shearbox.end`` metadata records); each log also carries them as its schemas' text.
"""

from __future__ import annotations

import json
import os
import re
import struct
from dataclasses import dataclass
from typing import Any, Dict, Iterator, List, Optional, Tuple

import numpy as np
import pandas as pd
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata
from mcap.stream_reader import StreamReader

from .errors import (
    CorruptLog,
    LogError,
    MissingChannel,
    MissingLog,
    NotAShearboxLog,
    TruncatedLog,
    UnsupportedLayout,
)

MCAP_MAGIC = b"\x89MCAP0\r\n"

STATE_TOPIC = "/state"
COLLISION_TOPIC = "/collisions"
OBSERVABLES_TOPIC = "/observables"
SCENE_TOPIC = "/scene"
RUN_METADATA = "shearbox"
END_METADATA = "shearbox.end"

# shearbox.State, layout version 2.
STATE_MAGIC = b"SBST"
STATE_VERSION = 2
STATE_HEADER = 64  # magic, version, t, delta, L, gamma, collisions, events, N
STATE_RECORD = 48  # x, y, z, Cx, Cy, Cz as f64
ENGINE_HEADER = 184
ENGINE_RECORD = 104
_STATE_HEAD = struct.Struct("<4sIddddQQQ")
assert _STATE_HEAD.size == STATE_HEADER

# shearbox.Collision, layout version 2: 52 packed bytes.
COLLISION_BYTES = 52
COLLISION_DTYPE = np.dtype(
    [
        ("t", "<f8"),
        ("i", "<u4"),
        ("j", "<u4"),
        ("dp", "<f8", (3,)),
        ("image", "<i4", (3,)),
    ]
)
assert COLLISION_DTYPE.itemsize == COLLISION_BYTES
assert [COLLISION_DTYPE.fields[k][1] for k in ("t", "i", "j", "dp", "image")] == [0, 8, 12, 16, 40]

# /observables JSON fields besides `exact`, in the schema's order.
OBSERVABLE_COLUMNS = [
    "t0",
    "t",
    "warmup",
    "temperature",
    "p_xx",
    "p_yy",
    "p_zz",
    "p_xy",
    "collision_rate",
    "kinetic_energy",
    "energy_residual",
]


def state_bytes(n: int) -> int:
    """Length of a /state message of ``n`` particles (248 + 152 n)."""
    return STATE_HEADER + ENGINE_HEADER + (STATE_RECORD + ENGINE_RECORD) * n


@dataclass
class State:
    """The physical part of one /state message."""

    t: float
    """Simulated time."""
    offset: float
    """Sliding-brick x offset delta(t) of the image layer above."""
    box_side: float
    """Box side L (the box is [-L/2, L/2)^3)."""
    shear_rate: float
    collisions: int
    """Collisions executed since the run started."""
    events: int
    """Events processed since the run started."""
    particles: np.ndarray
    """N x 6 float64: x, y, z, Cx, Cy, Cz (C = peculiar velocity)."""
    origin: float
    """Time the run started (first field of the engine section)."""


def decode_state(data: bytes, path: object = "<message>") -> State:
    """Decode the physical part of a /state message, checking its magic, version and length."""
    if len(data) < STATE_HEADER or bytes(data[:4]) != STATE_MAGIC:
        raise CorruptLog(
            path, f"a /state message is not a shearbox.State ({len(data)} bytes, no SBST header)"
        )
    magic, version, t, delta, side, shear, collisions, events, n = _STATE_HEAD.unpack_from(data, 0)
    if version != STATE_VERSION:
        raise UnsupportedLayout(
            path, f"a /state message has layout version {version}; this package reads {STATE_VERSION}"
        )
    expected = state_bytes(n)
    if len(data) != expected:
        raise CorruptLog(
            path, f"a /state message for {n} particles has {len(data)} bytes instead of {expected}"
        )
    particles = (
        np.frombuffer(data, dtype="<f8", count=6 * n, offset=STATE_HEADER)
        .reshape(n, 6)
        .astype(np.float64)  # a native, writeable copy
    )
    (origin,) = struct.unpack_from("<d", data, STATE_HEADER + STATE_RECORD * n)
    return State(t, delta, side, shear, collisions, events, particles, origin)


def decode_collisions(messages: List[bytes], path: object = "<message>") -> np.ndarray:
    """Decode /collisions messages into a structured array of ``COLLISION_DTYPE``."""
    for data in messages:
        if len(data) != COLLISION_BYTES:
            raise CorruptLog(
                path,
                f"a /collisions message has {len(data)} bytes instead of {COLLISION_BYTES} "
                "(layout version 2; version 1 had 16)",
            )
    return np.frombuffer(b"".join(messages), dtype=COLLISION_DTYPE).copy()


_BOOL = {"true": True, "false": False}


def _typed_run_metadata(raw: Dict[str, str]) -> Dict[str, Any]:
    out: Dict[str, Any] = dict(raw)
    for key, kind in (("seed", int), ("state_every", int), ("scene_fps", float)):
        if key in raw:
            try:
                out[key] = kind(raw[key])
            except ValueError:
                pass
    if raw.get("collisions") in _BOOL:
        out["collisions"] = _BOOL[raw["collisions"]]
    if "scenario" in raw:
        out["scenario_fields"] = parse_scenario(raw["scenario"])
    return out


def _typed_end_metadata(raw: Dict[str, str]) -> Dict[str, Any]:
    out: Dict[str, Any] = dict(raw)
    for key, kind in (
        ("time", float),
        ("collisions", int),
        ("events", int),
        ("energy_identity_residual", float),
        ("energy_balance", float),
    ):
        if key in raw:
            try:
                out[key] = kind(raw[key])
            except ValueError:
                pass
    if raw.get("partial") in _BOOL:
        out["partial"] = _BOOL[raw["partial"]]
    return out


_FIELD = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*:\s*(.*?),?\s*$")


def _ron_value(text: str) -> Any:
    text = text.strip()
    if text == "None":
        return None
    m = re.fullmatch(r"Some\((.*)\)", text)
    if m:
        return _ron_value(m.group(1))
    if text in _BOOL:
        return _BOOL[text]
    if re.fullmatch(r"[+-]?\d+", text):
        return int(text)
    try:
        return float(text)
    except ValueError:
        pass
    if len(text) >= 2 and text[0] == text[-1] == '"':
        return text[1:-1]
    return text  # an enum variant (MD, DSMC) or a nested value, as written


def parse_scenario(ron: str) -> Dict[str, Any]:
    """The top-level fields of a scenario as the log records it (one ``field: value,`` a line):
    numbers, booleans, ``None`` (as None), ``Some(x)`` (as x); anything else as its RON text."""
    fields: Dict[str, Any] = {}
    for line in ron.splitlines():
        m = _FIELD.match(line)
        if m:
            fields[m.group(1)] = _ron_value(m.group(2))
    return fields


def _describe(e: BaseException) -> str:
    text = str(e).strip()
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


class Log:
    """A shearbox MCAP log. Made by :func:`open_log`; each reading method streams the file
    again from its start, so memory does not grow with the log (except :meth:`collisions`
    and :meth:`observables`, which return whole arrays)."""

    def __init__(self, path: object, complete_chunks_only: bool = False):
        self.path = os.fspath(path)
        self.complete_chunks_only = bool(complete_chunks_only)
        try:
            size = os.path.getsize(self.path)
            with open(self.path, "rb") as f:
                head = f.read(len(MCAP_MAGIC))
                f.seek(max(size - len(MCAP_MAGIC), 0))
                tail = f.read(len(MCAP_MAGIC))
        except FileNotFoundError:
            raise MissingLog(self.path, "no such file") from None
        except OSError as e:
            raise MissingLog(self.path, f"cannot be read: {e.strerror or e}") from None
        self.size = size
        if head != MCAP_MAGIC:
            raise NotAShearboxLog(self.path, "not an MCAP file (no MCAP magic at the start)")
        #: Whether the file ends with its footer and closing magic (a finished log).
        self.complete = size >= 2 * len(MCAP_MAGIC) and tail == MCAP_MAGIC
        if not self.complete and not self.complete_chunks_only:
            raise TruncatedLog(
                self.path,
                f"truncated log: the file ends at byte {size} without its MCAP footer "
                "(cut short, or a killed writer's .partial file); "
                "open it with complete_chunks_only=True to read its complete chunks",
            )
        #: Why the reading of a truncated file stops (None until found, or for a whole file).
        self.truncation: Optional[str] = None
        self._channels: Optional[Dict[str, int]] = None
        #: Messages per topic, from the summary section (None for a truncated file).
        self.message_counts: Optional[Dict[str, int]] = None
        raw_run, raw_end = None, None
        if self.complete:
            raw_run, raw_end = self._read_summary()
        else:
            raw_run, raw_end = self._scan_metadata()
        if raw_run is None:
            raise NotAShearboxLog(
                self.path, f'not a shearbox log: no "{RUN_METADATA}" metadata record'
            )
        #: The "shearbox" metadata record: scenario (RON text), version, seed, state_every,
        #: scene_fps, collisions, state_layout (and resumed_from for a continued run), typed;
        #: plus scenario_fields, the scenario's top-level fields parsed.
        self.metadata: Dict[str, Any] = _typed_run_metadata(raw_run)
        #: The "shearbox.end" record (partial, error, time, collisions, events and the summary's
        #: energy_identity_residual and energy_balance), typed; None if the log has none.
        self.end: Optional[Dict[str, Any]] = (
            _typed_end_metadata(raw_end) if raw_end is not None else None
        )
        if self._channels is not None and STATE_TOPIC not in self._channels:
            raise NotAShearboxLog(self.path, f"not a shearbox log: no {STATE_TOPIC} channel")

    def __repr__(self) -> str:
        kind = "complete" if self.complete else "truncated"
        return f"<shearbox.Log {self.path!r} ({kind}, {self.size} bytes)>"

    # -- opening -----------------------------------------------------------------------------

    def _read_summary(self) -> Tuple[Optional[Dict[str, str]], Optional[Dict[str, str]]]:
        """Metadata and channels of a finished file, from its summary section."""
        run, end = None, None
        try:
            with open(self.path, "rb") as f:
                reader = make_reader(f)
                summary = reader.get_summary()
                if summary is None:
                    # No summary section: find them by streaming.
                    return self._scan_metadata()
                self._channels = {c.topic: c.id for c in summary.channels.values()}
                if summary.statistics is not None:
                    counts = summary.statistics.channel_message_counts
                    self.message_counts = {
                        c.topic: counts.get(c.id, 0) for c in summary.channels.values()
                    }
                for m in reader.iter_metadata():
                    if m.name == RUN_METADATA and run is None:
                        run = dict(m.metadata)
                    elif m.name == END_METADATA:
                        end = dict(m.metadata)
        except LogError:
            raise
        except Exception as e:
            raise CorruptLog(self.path, f"its summary section does not read: {_describe(e)}") from None
        return run, end

    def _scan_metadata(self) -> Tuple[Optional[Dict[str, str]], Optional[Dict[str, str]]]:
        """Metadata of a file without a usable summary: stream its top-level records (chunks
        are read but not unpacked)."""
        run, end = None, None
        with open(self.path, "rb") as f:
            records = StreamReader(f, emit_chunks=True).records
            while True:
                try:
                    record = next(records)
                except StopIteration:
                    break
                except Exception as e:
                    self.truncation = _describe(e)
                    break
                if isinstance(record, Metadata):
                    if record.name == RUN_METADATA and run is None:
                        run = dict(record.metadata)
                    elif record.name == END_METADATA:
                        end = dict(record.metadata)
        return run, end

    # -- streaming ---------------------------------------------------------------------------

    def _messages(self, topic: str) -> Iterator[Message]:
        """The messages on ``topic`` in file order. A whole file must read to its end; a
        truncated one (opened with complete_chunks_only) is read up to its last complete
        chunk. Raises MissingChannel if the log has no such channel."""
        channel: Optional[int] = None
        if self._channels is not None and topic not in self._channels:
            raise MissingChannel(self.path, f"the log has no {topic} channel")
        with open(self.path, "rb") as f:
            # Records of a chunk are handed out only once the whole chunk is read, unpacked
            # and its CRC checked, so a file cut short yields its complete chunks only.
            records = StreamReader(f, validate_crcs=True).records
            while True:
                try:
                    record = next(records)
                except StopIteration:
                    break
                except Exception as e:
                    why = _describe(e)
                    if not self.complete and self.complete_chunks_only:
                        self.truncation = why
                        break
                    if self.complete:
                        raise CorruptLog(self.path, f"the log does not read to its end: {why}") from None
                    raise TruncatedLog(self.path, f"truncated log: {why}") from None
                if isinstance(record, Channel):
                    if record.topic == topic:
                        channel = record.id
                elif isinstance(record, Message):
                    if record.channel_id == channel:
                        yield record
        if channel is None:
            where = "" if self.complete else " in its complete chunks"
            raise MissingChannel(self.path, f"the log has no {topic} channel{where}")

    def frames(self) -> Iterator[State]:
        """Every /state message decoded (time, sliding offset, box, counters, particles)."""
        for m in self._messages(STATE_TOPIC):
            yield decode_state(m.data, self.path)

    def states(self) -> Iterator[Tuple[float, np.ndarray]]:
        """``(t, array)`` per /state message, array N x 6 float64 (x, y, z, Cx, Cy, Cz),
        bit for bit as logged."""
        for frame in self.frames():
            yield frame.t, frame.particles

    def collisions(self) -> np.ndarray:
        """Every /collisions message as a structured array with fields t (f8), i, j (u4),
        dp (3 f8: momentum change of i; j receives -dp) and image (3 i4: the image of j that i
        hit). Raises MissingChannel for a log written without --collisions."""
        datas = [m.data for m in self._messages(COLLISION_TOPIC)]
        return decode_collisions(datas, self.path)

    def observables(self, exact: bool = False) -> pd.DataFrame:
        """One row per /observables message (bin): t0, t, warmup, temperature, p_xx, p_yy,
        p_zz, p_xy, collision_rate, kinetic_energy, energy_residual (JSON null as NaN). With
        ``exact=True`` a column ``exact`` holds each bin's sums as the run holds them."""
        rows = []
        for m in self._messages(OBSERVABLES_TOPIC):
            try:
                rows.append(json.loads(m.data))
            except ValueError as e:
                raise CorruptLog(self.path, f"an /observables message is not JSON: {e}") from None
        columns = OBSERVABLE_COLUMNS + (["exact"] if exact else [])
        frame = pd.DataFrame({c: [r.get(c) for r in rows] for c in columns}, columns=columns)
        for c in OBSERVABLE_COLUMNS:
            if c == "warmup":
                frame[c] = frame[c].astype(bool)
            else:
                frame[c] = pd.to_numeric(frame[c], errors="coerce").astype(np.float64)
        return frame


def open_log(path: object, complete_chunks_only: bool = False) -> Log:
    """Open a shearbox MCAP log.

    Raises MissingLog, NotAShearboxLog (not MCAP, or no shearbox metadata / no /state), or
    TruncatedLog (no footer: a copy cut short or a killed writer's ``.partial`` file). With
    ``complete_chunks_only=True`` a truncated file opens and its readers return what its
    complete chunks hold (``Log.complete`` is then False).
    """
    return Log(path, complete_chunks_only)
