"""Hostile MAVLink byte streams for the reliability tests, seeded.

`fuzz_frames(n, seed)` mixes five kinds of frame (fractions in `KINDS`):
- `random`: random bytes, half of them starting with the MAVLink 2 magic 0xFD;
- `truncated`: a valid MAVLink 2 frame cut short (the parser then reads into the next frame);
- `bad_crc`: a valid frame with its checksum or one payload byte changed;
- `garbage_autopilot`: a valid ardupilotmega message of a random type from the autopilot's own
  system and component id, every field random: NaN, +-inf, extreme and random floats, the
  extreme and random values of each integer type, random bytes in strings;
- `garbage_other`: the same from another system or component id.
"""

from __future__ import annotations

import math
import os
import random

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

KINDS = {"random": 0.15, "truncated": 0.15, "bad_crc": 0.15, "garbage_autopilot": 0.35,
         "garbage_other": 0.20}

_INT_RANGES = {"int8_t": (-2**7, 2**7 - 1), "uint8_t": (0, 2**8 - 1),
               "int16_t": (-2**15, 2**15 - 1), "uint16_t": (0, 2**16 - 1),
               "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1),
               "int64_t": (-2**63, 2**63 - 1), "uint64_t": (0, 2**64 - 1),
               "uint8_t_mavlink_version": (0, 2**8 - 1)}
_SPECIAL_FLOATS = (math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 1e-30, -1e-30, 0.0, 1e9)
_CLASSES = sorted(mavlink.mavlink_map.values(), key=lambda c: c.id)


def _float(rng: random.Random) -> float:
    if rng.random() < 0.6:
        return rng.choice(_SPECIAL_FLOATS)
    return rng.uniform(-1e6, 1e6)


def _int(rng: random.Random, ftype: str) -> int:
    lo, hi = _INT_RANGES[ftype]
    r = rng.random()
    if r < 0.3:
        return lo
    if r < 0.6:
        return hi
    if r < 0.7:
        return 0
    return rng.randint(lo, hi)


def _value(rng: random.Random, ftype: str, length: int):
    if ftype == "char":
        return bytes(rng.randrange(256) for _ in range(max(length, 1)))
    one = (lambda: _float(rng)) if ftype in ("float", "double") else (lambda: _int(rng, ftype))
    return [one() for _ in range(length)] if length else one()


def random_message(rng: random.Random):
    """A message of a random ardupilotmega type with every field random (see module doc)."""
    cls = rng.choice(_CLASSES)
    args = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        length = cls.array_lengths[cls.ordered_fieldnames.index(name)]
        args.append(_value(rng, ftype, length))
    return cls(*args)


def pack(msg, sysid: int, compid: int, seq: int = 0) -> bytes:
    """The MAVLink 2 frame of `msg` as sent by (sysid, compid)."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.seq = seq % 256
    return bytes(msg.pack(mav))


def _valid_frame(rng: random.Random, sysid: int, compid: int) -> bytes:
    while True:
        try:
            return pack(random_message(rng), sysid, compid, rng.randrange(256))
        except Exception:  # noqa: BLE001 - a value struct cannot pack: draw another message
            continue


def fuzz_frames(n: int, seed: int, autopilot=(1, 1)) -> list[tuple[str, bytes]]:
    """`n` hostile frames as (kind, bytes), kinds mixed as in `KINDS`, reproducible by seed."""
    rng = random.Random(seed)
    kinds, weights = zip(*KINDS.items())
    out = []
    for _ in range(n):
        kind = rng.choices(kinds, weights)[0]
        if kind == "random":
            body = bytes(rng.randrange(256) for _ in range(rng.randint(1, 280)))
            frame = (b"\xfd" + body) if rng.random() < 0.5 else body
        elif kind == "truncated":
            full = _valid_frame(rng, *autopilot)
            frame = full[:rng.randint(1, len(full) - 1)]
        elif kind == "bad_crc":
            b = bytearray(_valid_frame(rng, *autopilot))
            if rng.random() < 0.5:
                k = len(b) - 1 - rng.randrange(2)           # the checksum
            else:
                k = rng.randrange(10, len(b) - 2)           # a payload byte
            b[k] ^= rng.randrange(1, 256)
            frame = bytes(b)
        elif kind == "garbage_autopilot":
            frame = _valid_frame(rng, *autopilot)
        else:
            if rng.random() < 0.7:      # another system
                other = (rng.choice([s for s in range(1, 256) if s != autopilot[0]]),
                         rng.randrange(256))
            else:                       # the autopilot's system, another component
                other = (autopilot[0], rng.choice([0, 2, 100, 190, 250]))
            frame = _valid_frame(rng, *other)
        out.append((kind, frame))
    return out
