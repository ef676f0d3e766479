"""Signals of a session and how they are laid out in the ring row and in the MCAP file.

The MCAP encoding, readable without our code:
- one channel per signal group; the group is the part of a signal's name before its first dot
  (`patient.position` and `patient.force` -> channel `/patient`; a name without a dot -> `/signals`);
- one message per tick and channel; `log_time` = `publish_time` = the session time in ns since the
  session start (`started_at` in metadata.json); `sequence` = the tick's index;
- schema encoding `ros2msg`, message encoding `cdr`: a message is the 4-byte CDR little-endian
  header `00 01 00 00` followed by the group's signals in the order of the schema, each a
  fixed-size array `float64[size]` or `float32[size]`; the float64 fields come first, so no field
  needs padding. Foxglove and Rerun decode it;
- the channel's metadata `signals` is a JSON list of `{"name", "size", "unit", "field", "dtype"}`
  in schema order: the full signal name, its SI unit and stored type for each schema field.

Storage type: the ring carries float64; a signal is stored as `float64` (default, lossless) or
`float32` (`SignalSpec(..., dtype="float32")`, 24-bit mantissa: far finer than an F/T sensor or an
encoder resolves, and half the disk: float64 samples hardly compress, ~7.7 bytes each).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from functools import cached_property

import numpy as np

CDR_LE_HEADER = b"\x00\x01\x00\x00"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
DTYPES = {"float64": "<f8", "float32": "<f4"}
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z0-9_]+)*$")


@dataclass(frozen=True)
class SignalSpec:
    """One recorded signal: `name` (`patient.position`), `size` (values per tick), SI `unit`
    (`m`, `N`, `m/s`, `""` for dimensionless; the units `lfd` reads without conversion)."""

    name: str
    size: int = 1
    unit: str = ""
    dtype: str = "float64"

    def check(self, where: str) -> None:
        from lfd.demonstrations import is_si_unit

        if not isinstance(self.name, str) or not _NAME.match(self.name):
            raise ValueError(f"{where}.name: must be dot-separated words of letters, digits and _ "
                             f"(e.g. patient.position), got {self.name!r}")
        if self.name == "time":
            raise ValueError(f"{where}.name: 'time' is the clock of every signal, not a signal")
        if not isinstance(self.size, int) or isinstance(self.size, bool) or self.size < 1:
            raise ValueError(f"{where}.size: must be an integer >= 1, got {self.size!r}")
        if not isinstance(self.unit, str) or not is_si_unit(self.unit):
            raise ValueError(f"{where}.unit: must be an SI unit such as m, N, m/s, N*m, rad or '' "
                             f"(dimensionless), got {self.unit!r}")
        if self.dtype not in DTYPES:
            raise ValueError(f"{where}.dtype: must be one of {', '.join(DTYPES)}, got {self.dtype!r}")

    def to_json(self) -> dict:
        return {"name": self.name, "size": self.size, "unit": self.unit, "dtype": self.dtype}

    @classmethod
    def from_json(cls, data: dict) -> "SignalSpec":
        return cls(data["name"], int(data["size"]), data["unit"], data.get("dtype", "float64"))


def as_specs(signals) -> list[SignalSpec]:
    """Validated SignalSpecs from SignalSpec, (name, size, unit) tuples or dicts."""
    specs = []
    for i, s in enumerate(signals):
        if isinstance(s, dict):
            s = SignalSpec(**s)
        elif not isinstance(s, SignalSpec):
            s = SignalSpec(*s)
        s.check(f"signals[{i}]")
        specs.append(s)
    if not specs:
        raise ValueError("signals: a recording needs at least one signal")
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"signals: names must be distinct ({', '.join(twice)} given twice)")
    return specs


def columns(specs: list[SignalSpec]) -> dict[str, slice]:
    """Signal name -> its slice of the ring row (in the given order)."""
    out, at = {}, 0
    for s in specs:
        out[s.name] = slice(at, at + s.size)
        at += s.size
    return out


def group_of(name: str) -> str:
    return name.split(".", 1)[0] if "." in name else "signals"


def _field(name: str, taken: set[str]) -> str:
    tail = name.split(".", 1)[1] if "." in name else name
    field = re.sub(r"_+", "_", re.sub(r"[^a-z0-9]", "_", tail.lower())).strip("_") or "value"
    if not field[0].isalpha():
        field = "f_" + field
    base, k = field, 2
    while field in taken:
        field, k = f"{base}_{k}", k + 1
    taken.add(field)
    return field


@dataclass(frozen=True)
class Channel:
    """One MCAP channel: a group of signals and where they lie in the ring row."""

    topic: str
    schema_name: str
    signals: tuple[SignalSpec, ...]
    fields: tuple[str, ...]
    index: dict  # field -> its positions in the ring row (without the time column)

    def schema_text(self) -> str:
        lines = [f"# {self.topic[1:]} signals of a rehab-studio session; time is the message's log_time"]
        lines += [f"{s.dtype}[{s.size}] {f}  # {s.name} ({s.unit or 'dimensionless'})"
                  for s, f in zip(self.signals, self.fields)]
        return "\n".join(lines) + "\n"

    @cached_property
    def message_dtype(self) -> np.dtype:
        return np.dtype([("cdr", "V4"), ("fields", record_dtype(self.signals, self.fields))])

    def encode(self, values: np.ndarray) -> np.ndarray:
        """Message data for each row of `values` (n, width of the ring row, without the time), as an
        (n,) structured array: the CDR header, then the fields."""
        record = np.empty(len(values), dtype=self.message_dtype)
        record["cdr"] = np.void(CDR_LE_HEADER)
        for s, f in zip(self.signals, self.fields):
            record["fields"][f] = values[:, self.index[f]].reshape(len(values), s.size)
        return record

    def value_places(self) -> list[tuple[int, int, str]]:
        """Where `encode` puts each stored value: (its byte offset in the message data, its column
        of the ring row without the time, its storage dtype), for packing many messages at once
        (`mcap_file.TickPacker`)."""
        message, fields = self.message_dtype, self.message_dtype["fields"]
        places = []
        for s, f in zip(self.signals, self.fields):
            kind = DTYPES[s.dtype]
            start, size = message.fields["fields"][1] + fields.fields[f][1], np.dtype(kind).itemsize
            places += [(start + k * size, int(column), kind) for k, column in enumerate(self.index[f])]
        return places

    def metadata(self) -> dict[str, str]:
        return {"signals": json.dumps([{**s.to_json(), "field": f} for s, f in zip(self.signals, self.fields)])}


def channels(specs: list[SignalSpec]) -> list[Channel]:
    cols = columns(specs)
    groups: dict[str, list[SignalSpec]] = {}
    for s in specs:
        groups.setdefault(group_of(s.name), []).append(s)
    out = []
    for group, members in groups.items():
        members.sort(key=lambda s: s.dtype != "float64")  # 8-byte fields first: no CDR padding
        taken: set[str] = set()
        fields = tuple(_field(s.name, taken) for s in members)
        index = {f: np.arange(cols[s.name].start, cols[s.name].stop) for s, f in zip(members, fields)}
        out.append(Channel(f"/{group}", f"rehab_studio/msg/{_type_name(group)}", tuple(members), fields, index))
    return out


def _type_name(group: str) -> str:
    return "".join(part.capitalize() for part in re.split(r"[^A-Za-z0-9]+", group) if part) or "Signals"


def record_dtype(specs, fields) -> np.dtype:
    return np.dtype([(f, DTYPES[s.dtype], (s.size,)) for s, f in zip(specs, fields)])


def channel_layout(metadata: dict[str, str]) -> tuple[list[SignalSpec], list[str], np.dtype]:
    """(specs, schema fields, message dtype) of a channel from its metadata `signals`."""
    described = json.loads(metadata["signals"])
    specs = [SignalSpec.from_json(d) for d in described]
    fields = [d["field"] for d in described]
    return specs, fields, np.dtype([("cdr", "V4"), ("fields", record_dtype(specs, fields))])


def decode_channel(metadata: dict[str, str], messages: np.ndarray) -> dict[str, tuple[SignalSpec, np.ndarray]]:
    """Signals of one channel from its messages (n,) in the channel's message dtype:
    name -> (spec, values (n, size) float64)."""
    specs, fields, _ = channel_layout(metadata)
    values = messages["fields"]
    return {s.name: (s, values[f].astype(np.float64).reshape(len(messages), s.size)) for s, f in zip(specs, fields)}
