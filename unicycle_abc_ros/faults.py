"""Fault models for the reliability suite: what an injector does to a stream of odometry.

Pure and clock-free: :class:`FaultInjector` takes a message record and its arrival time and
returns what to publish and when. The ROS shell (``ros/fault_injector_node.py``) only moves
messages. Each fault acts inside its window ``[start_s, start_s + duration_s)`` of stream time.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace

import numpy as np
import yaml

from unicycle_abc_ros.errors import ConfigError

__all__ = ['FAULT_KINDS', 'STREAMS', 'Fault', 'FaultInjector', 'OdomRecord', 'faults_from_dicts', 'parse_faults']

#: kind -> what it does
FAULT_KINDS = {
    'dropout': 'publish nothing in the window',
    'delay': 'publish each message delay_s (+ uniform jitter_s) late',
    'reorder': 'swap each pair of consecutive messages: stamps arrive out of order',
    'duplicate': 'publish each message twice with the same stamp',
    'teleport': 'jump the pose by (dx, dy) and turn it by dtheta about itself, from the window start on',
    'nan': 'set field `field` to NaN',
    'inf': 'set field `field` to +inf',
    'bad_quaternion': 'scale the orientation quaternion by `scale` (non-unit)',
    'wrong_frame': "set header.frame_id to `frame_id` (default 'map')",
    'stale_stamp': 'freeze header.stamp at the window start while messages keep coming',
}

_FIELDS = ('x', 'y', 'qx', 'qy', 'qz', 'qw', 'v', 'omega')

#: The streams an injector relays; a fault names its stream with the key ``stream`` (default odom).
STREAMS = ('odom', 'reference')


@dataclass(frozen=True)
class OdomRecord:
    """The fields of nav_msgs/Odometry that faults touch."""

    stamp_ns: int
    frame_id: str
    x: float
    y: float
    qx: float
    qy: float
    qz: float
    qw: float
    v: float
    omega: float


@dataclass(frozen=True)
class Fault:
    kind: str
    start_s: float = 0.0
    duration_s: float = math.inf
    delay_s: float = 0.0
    jitter_s: float = 0.0
    dx: float = 0.0
    dy: float = 0.0
    dtheta: float = 0.0
    field: str = 'x'
    scale: float = 2.0
    frame_id: str = 'map'

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            msg = f'fault kind must be one of {", ".join(FAULT_KINDS)}; got {self.kind!r}'
            raise ConfigError(msg)
        if self.field not in _FIELDS:
            msg = f'fault field must be one of {", ".join(_FIELDS)}; got {self.field!r}'
            raise ConfigError(msg)
        if not (self.duration_s > 0 and self.delay_s >= 0 and self.jitter_s >= 0):
            msg = f'fault needs duration_s > 0, delay_s >= 0, jitter_s >= 0: {self!r}'
            raise ConfigError(msg)

    def active(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.start_s + self.duration_s


def _rotate_quaternion_z(rec: OdomRecord, dtheta: float) -> tuple[float, float, float, float]:
    # q_out = q_z(dtheta) * q for a planar rotation.
    c, s = math.cos(0.5 * dtheta), math.sin(0.5 * dtheta)
    return (
        c * rec.qx - s * rec.qy,
        c * rec.qy + s * rec.qx,
        c * rec.qz + s * rec.qw,
        c * rec.qw - s * rec.qz,
    )


def _teleport(rec: OdomRecord, anchor: tuple[float, float], f: Fault) -> OdomRecord:
    # The frame change of a relocalisation: rotate by dtheta about the pose at the jump (anchor),
    # then shift by (dx, dy). Motion after the jump stays consistent with the jumped heading.
    c, s = math.cos(f.dtheta), math.sin(f.dtheta)
    rx, ry = rec.x - anchor[0], rec.y - anchor[1]
    qx, qy, qz, qw = _rotate_quaternion_z(rec, f.dtheta)
    return replace(
        rec, x=anchor[0] + f.dx + c * rx - s * ry, y=anchor[1] + f.dy + s * rx + c * ry, qx=qx, qy=qy, qz=qz, qw=qw
    )


class FaultInjector:
    """Applies a list of faults to a stream. ``push`` returns ``[(publish_at_s, record), ...]``.

    A teleport is a jump of the pose estimate, as a relocalisation or a kidnapped robot makes it: at
    its first message the pose moves by ``(dx, dy)`` and turns by ``dtheta`` about itself, and every
    later pose is carried along by the same rigid frame change, so the motion that follows is
    consistent with the jumped heading. It persists after its window opens.
    """

    def __init__(self, faults: list[Fault], seed: int = 0) -> None:
        self.faults = list(faults)
        self._anchors: dict[int, tuple[float, float]] = {}  # teleport index -> position at its jump
        self._rng = np.random.default_rng(seed)
        self._held: OdomRecord | None = None  # reorder: the message waiting for its successor
        self._frozen_stamp: int | None = None
        self.dropped = 0
        self.injected = 0

    def push(self, t_s: float, rec: OdomRecord) -> list[tuple[float, OdomRecord]]:
        """Feed one message that arrived at stream time ``t_s`` [s]."""
        active = [f for f in self.faults if f.active(t_s)]
        for i, f in enumerate(self.faults):
            if f.kind == 'teleport' and t_s >= f.start_s:
                rec = _teleport(rec, self._anchors.setdefault(i, (rec.x, rec.y)), f)
        if not any(f.kind == 'stale_stamp' for f in active):
            self._frozen_stamp = None
        if active:
            self.injected += 1
        out_delay = 0.0
        copies = 1
        for f in active:
            kind = f.kind
            if kind == 'dropout':
                self.dropped += 1
                return []
            if kind == 'delay':
                out_delay += f.delay_s + (self._rng.uniform(0.0, f.jitter_s) if f.jitter_s else 0.0)
            elif kind == 'duplicate':
                copies = 2
            elif kind in ('nan', 'inf'):
                bad = math.nan if kind == 'nan' else math.inf
                rec = replace(rec, **{f.field: bad})
            elif kind == 'bad_quaternion':
                rec = replace(rec, qx=rec.qx * f.scale, qy=rec.qy * f.scale, qz=rec.qz * f.scale, qw=rec.qw * f.scale)
            elif kind == 'wrong_frame':
                rec = replace(rec, frame_id=f.frame_id)
            elif kind == 'stale_stamp':
                if self._frozen_stamp is None:
                    self._frozen_stamp = rec.stamp_ns
                rec = replace(rec, stamp_ns=self._frozen_stamp)
        out = [(t_s + out_delay, rec)] * copies
        if any(f.kind == 'reorder' for f in active):
            if self._held is None:
                self._held = rec
                return []
            first, self._held = self._held, None
            return [(t_s + out_delay, rec), (t_s + out_delay, first)]
        if self._held is not None:  # window closed with one message held: release it in order
            held, self._held = self._held, None
            out = [(t_s + out_delay, held), *out]
        return out


def faults_from_dicts(items: Sequence[Mapping[str, object]]) -> dict[str, list[Fault]]:
    """``{stream: [Fault, ...]}`` from dicts of :class:`Fault` fields plus an optional ``stream``.

    Raises :class:`ConfigError` naming the offending entry.
    """
    names = {f.name for f in fields(Fault)}
    out: dict[str, list[Fault]] = {stream: [] for stream in STREAMS}
    for i, item in enumerate(items):
        if not isinstance(item, Mapping):
            msg = f'fault {i} must be a mapping of Fault fields, got {item!r}'
            raise ConfigError(msg)
        entry = dict(item)
        stream = entry.pop('stream', STREAMS[0])
        unknown = set(entry) - names
        if stream not in STREAMS or unknown:
            msg = f'fault {i}: stream must be one of {", ".join(STREAMS)} and keys Fault fields; got {item!r}'
            raise ConfigError(msg)
        try:
            out[stream].append(Fault(**entry))
        except TypeError as err:
            msg = f'fault {i}: {err}'
            raise ConfigError(msg) from err
    return out


def parse_faults(text: str) -> dict[str, list[Fault]]:
    """:func:`faults_from_dicts` of a YAML (or JSON) list; an empty string means no faults."""
    try:
        items = yaml.safe_load(text) if text.strip() else []
    except yaml.YAMLError as err:
        msg = f'faults is not YAML/JSON: {err}'
        raise ConfigError(msg) from err
    if not isinstance(items, list):
        msg = f'faults must be a list of mappings, got {items!r}'
        raise ConfigError(msg)
    return faults_from_dicts(items)
