"""Message-loss accounting of the recorder, per publisher; ROS-free.

rclpy (Jazzy) gives a subscription each message's publication sequence number, but not the
publisher's GID, so :class:`PublisherStreams` tells the publishers of a topic apart by their numbers
and by the graph's endpoint count (see its docstring): a gap is counted only against the same
publisher's previous number, and never more than that publisher numbered.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

__all__ = ['PublisherStreams', 'SequenceGapCounter', 'SequenceStream']


class SequenceGapCounter:
    """Single-publisher gap counter, kept for callers of the old API; the node uses :class:`PublisherStreams`.

    A number that does not increase starts over without counting; with ``single_publisher`` false
    nothing is counted.
    """

    def __init__(self) -> None:
        self.last: int | None = None
        self.lost = 0

    def observe(self, seq: int | None, single_publisher: bool) -> int:
        """Record sequence number ``seq``; return how many messages were lost just before it."""
        if seq is None or seq <= 0:
            return 0
        gap = 0
        if single_publisher and self.last is not None and seq > self.last + 1:
            gap = seq - self.last - 1
            self.lost += gap
        self.last = seq
        return gap


@dataclass
class SequenceStream:
    """The messages of one publisher (as far as its numbers tell) on one topic."""

    index: int  # order of appearance on the topic, from 1
    first: int  # first publication sequence number received
    last: int  # newest one received
    born_tick: int  # PublisherStreams' message counter at the first message
    born_s: float  # [s], caller's clock (monotonic) at the first message
    fed_tick: int
    fed_s: float
    received: int = 1
    lost: int = 0  # gaps counted inside this stream
    provisional: bool = False  # started with a gap after some other stream: may still merge into it
    publishers: int = 0  # endpoints in the graph at its first message
    gid: bytes | None = None  # the graph endpoint it was matched to, if any
    node: str = ''  # that endpoint's node name
    retired: bool = False

    @property
    def numbered(self) -> int:
        """Messages this publisher numbered while recorded (received + lost); never more than it sent."""
        return self.last - self.first + 1

    def label(self) -> str:
        gid = self.gid.hex()[:24] if self.gid else 'unmatched'
        return f'{self.node or "?"} [#{self.index}, gid {gid}]'


class _Endpoint(NamedTuple):
    node: str
    first_seen_s: float


class PublisherStreams:
    """Messages lost on one topic, counted per publisher from publication sequence numbers.

    Jazzy's rclpy gives no publisher id with a message, only its publication sequence number
    (per DDS writer: 1, 2, 3, ... from the writer's creation, whether anyone listens or not); the
    graph gives each publisher's endpoint GID and node name, polled, so late. Numbers are sorted
    into *streams*, each meant to be one publisher:

    * a number ``s`` joins the live stream whose last number is ``s - 1`` (of several, the most
      recently fed; a recently retired stream is revived the same way): consecutive, no gap;
    * any other number starts a new stream. It is *provisional* (it may be a publisher's next
      message after a loss) when some live stream ends below ``s``; else it is a new publisher at
      once (a restarted one starts below every stream);
    * ``grace_s`` after it started (at :meth:`close`, at once) a provisional stream is merged into
      the *orphan*, and the gap between them is counted, if all of these hold: the orphan got
      nothing since the provisional stream started and ends below it; its endpoint was in the graph
      from its last message until the provisional stream's last, and no endpoint left in between;
      as many other streams were born since its last message as endpoints appeared since (the
      graph lags behind the data: this may be a new publisher's first message); every
      publisher in the graph, now and when the provisional stream started, holds a stream. Of
      several orphans, the one with the largest last number (the smaller gap). Otherwise the
      provisional stream is a new publisher;
    * streams are matched to unclaimed endpoints (see :meth:`_match_all`); a provisional stream that
      gets one cannot merge while that endpoint is unexplained. A stream is retired when its
      endpoint leaves; with more live streams than publishers,
      streams not fed for ``stale_s`` are retired, least recently fed first.

    Guarantee: with no message lost, nothing is counted, whatever publishers come, go, restart or
    share a name. Every message of a publisher but its first finds its predecessor as the last
    number of a live or recently retired stream; a first message merges into nothing, because it
    starts below every stream, or its publisher has no stream yet while in the graph, or it appeared
    since the would-be orphan's last message with no stream to explain it. A run of N lost messages
    of one publisher is counted as exactly N, against it, when no publisher left between its last
    message before the loss and the next one, and every publisher of the graph had sent by
    ``grace_s`` after that. A stream's count never exceeds what it numbered: ``lost = last - first +
    1 - received``. Limits: a loss while a publisher leaves, or while one of the graph sends nothing,
    is not counted (an undercount, never a false loss); a loss before a stream's first or after its
    last recorded message cannot be seen; a false loss needs a new publisher that is still not in
    the graph ``grace_s`` after its first message arrived, with its number above a stream that fell
    silent just before; two publishers whose numbers coincide may swap streams (the counts per
    stream then mix them; the total is unchanged).
    """

    def __init__(self, grace_s: float = 0.5, stale_s: float = 2.0, dormant: int = 16) -> None:
        self.grace_s = grace_s
        self.stale_s = stale_s
        self.live: list[SequenceStream] = []
        self.retired: list[SequenceStream] = []
        self._dormant: deque[SequenceStream] = deque(maxlen=dormant)
        self._endpoints: dict[bytes, _Endpoint] = {}  # present in the graph
        self._claimed: set[bytes] = set()
        self._appeared: deque[tuple[int, bytes]] = deque(maxlen=64)  # (message counter, endpoint) on appearing
        self._left: dict[bytes, int] = {}  # endpoint -> message counter when it left the graph (the last 64)
        self._born = 0
        self._publishers: int | None = None  # endpoints in the graph; None before the first graph()
        self._tick = 0
        self.unnumbered = 0  # messages without a sequence number (an rmw that gives none)

    @property
    def lost(self) -> int:
        return sum(s.lost for s in self.streams)

    @property
    def streams(self) -> list[SequenceStream]:
        """Every stream so far, in order of appearance."""
        return sorted([*self.retired, *self.live], key=lambda s: s.index)

    def observe(self, seq: int | None, now_s: float) -> None:
        """One received message with publication sequence number ``seq``, at ``now_s`` [s]."""
        if seq is None or seq <= 0:
            self.unnumbered += 1
            return
        self._tick += 1
        best = None
        for stream in self.live:
            if stream.last == seq - 1 and (best is None or stream.fed_tick > best.fed_tick):
                best = stream
        if best is None:
            best = next((s for s in reversed(self._dormant) if s.last == seq - 1), None)
            if best is not None:  # retired too early (its endpoint looked gone, or it looked stale)
                self._dormant.remove(best)
                self.retired.remove(best)
                best.retired = False
                self.live.append(best)
        if best is not None:
            best.last, best.fed_tick, best.fed_s = seq, self._tick, now_s
            best.received += 1
            return
        self._born += 1
        stream = SequenceStream(self._born, seq, seq, self._tick, now_s, self._tick, now_s)
        stream.provisional = any(s.last < seq for s in self.live)  # it may continue one of those
        stream.publishers = self._publishers or 0
        self.live.append(stream)
        if not stream.provisional:  # a provisional one competes at the next graph() with what arrives meanwhile
            self._match_all()

    def graph(self, endpoints: dict[bytes, str], now_s: float) -> list[tuple[SequenceStream, int]]:
        """The topic's publishers now (endpoint GID -> node name); returns the gaps this counted."""
        gone = [g for g in self._endpoints if g not in endpoints]
        new = [g for g in endpoints if g not in self._endpoints]
        self._appeared.extend((self._tick, gid) for gid in new)
        for gid in gone:
            del self._endpoints[gid]
            self._left[gid] = self._tick
            if len(self._left) > 64:
                del self._left[next(iter(self._left))]
        for gid in new:
            self._endpoints[gid] = _Endpoint(endpoints[gid], now_s)
        for gid, node in endpoints.items():  # a node name may be learnt after its endpoint
            if self._endpoints[gid].node != node:
                self._endpoints[gid] = self._endpoints[gid]._replace(node=node)
                for stream in self.live:
                    if stream.gid == gid:
                        stream.node = node
        self._publishers = len(endpoints)
        self._match_all()  # before resolving: a stream that got its endpoint explains that appearance
        gaps = self.resolve(now_s)
        self._match_all()
        if any(s.provisional for s in self.live):  # a stream to retire may still be the orphan of one
            return gaps
        for stream in [s for s in self.live if s.gid is not None and s.gid not in self._endpoints]:
            self._retire(stream)
        excess = len(self.live) - self._publishers
        if excess > 0:
            stale = [s for s in self.live if not s.provisional and now_s - s.fed_s >= self.stale_s]
            stale.sort(key=lambda s: s.fed_tick)
            for stream in stale[:excess]:
                self._retire(stream)
        return gaps

    def resolve(self, now_s: float, final: bool = False) -> list[tuple[SequenceStream, int]]:
        """Decide the provisional streams older than ``grace_s`` (all with ``final``): merge or keep."""
        gaps = []
        for stream in sorted((s for s in self.live if s.provisional), key=lambda s: s.born_tick):
            if not final and now_s - stream.born_s < self.grace_s:
                break
            confirmed = [s for s in self.live if not s.provisional]
            present = self._present()
            here = {id(s) for s in present}
            # The orphan's publisher must have been in the graph from its last message until this stream
            # stopped being fed: one that left before cannot have sent it, nor one still sending after.
            # A leave seen at this stream's last tick was seen after that message: it was still there.
            orphans = [
                s
                for s in confirmed
                if s.born_tick < stream.born_tick
                and s.fed_tick < stream.born_tick
                and s.last < stream.first
                and (id(s) in here or stream.fed_tick <= self._left.get(s.gid, -1))
                and not any(s.fed_tick <= tick < stream.born_tick for tick in self._left.values())
            ]
            orphan = max(orphans, key=lambda s: (s.last, s.fed_tick), default=None)
            # Every publisher of the graph, now and when this stream started, has a stream already:
            # this one cannot be another. And no publisher appeared since the orphan's last message
            # (this may be the first message of one: the graph often lags behind the data).
            # (A stream whose publisher left after this one started counts: it was there, with its stream.)
            held = sum(1 for s in confirmed if id(s) in here or self._left.get(s.gid, -1) >= stream.born_tick)
            full = self._publishers is not None and held >= max(self._publishers, stream.publishers)
            if full and orphan is not None and self._explained(orphan.fed_tick, stream):
                gap = stream.first - orphan.last - 1
                orphan.lost += gap + stream.lost
                orphan.received += stream.received
                orphan.last, orphan.fed_tick, orphan.fed_s = stream.last, stream.fed_tick, stream.fed_s
                self.live.remove(stream)
                if stream.gid is not None:  # it was not that endpoint's publisher after all
                    self._claimed.discard(stream.gid)
                gaps.append((orphan, gap))
            else:
                stream.provisional = False
        return gaps

    def close(self, now_s: float) -> list[tuple[SequenceStream, int]]:
        """Decide every provisional stream; the counts are final."""
        return self.resolve(now_s, final=True)

    def _explained(self, since_tick: int, stream: SequenceStream) -> bool:
        """Whether the endpoints that appeared from ``since_tick`` on are as many as the streams born since.

        Each new publisher starts a stream; if there are fewer, ``stream`` may be one's first message.
        """
        appeared = sum(1 for tick, _ in self._appeared if tick >= since_tick)
        if not appeared:
            return True
        born = sum(
            1 for s in (*self.live, *self.retired) if s is not stream and not s.provisional and s.born_tick > since_tick
        )
        return born >= appeared

    def _present(self) -> list[SequenceStream]:
        """The confirmed live streams whose endpoint is in the graph (or not known)."""
        return [s for s in self.live if not s.provisional and (s.gid is None or s.gid in self._endpoints)]

    def _match_all(self) -> None:
        """Match unmatched streams (provisional ones too) to unclaimed endpoints.

        Preferred, in order: a stream fed since the endpoint appeared (a silent one may be a publisher
        the graph never showed), a confirmed one, the one that started nearest the appearance.
        """
        free = [(g, e) for g, e in self._endpoints.items() if g not in self._claimed]
        waiting = [s for s in self.live if s.gid is None]
        pairs = sorted(
            (s.fed_s < e.first_seen_s, s.provisional, abs(e.first_seen_s - s.born_s), -s.born_tick, i, j)
            for i, (g, e) in enumerate(free)
            for j, s in enumerate(waiting)
        )
        for *_, i, j in pairs:
            (gid, endpoint), stream = free[i], waiting[j]
            if gid in self._claimed or stream.gid is not None:
                continue
            self._claimed.add(gid)
            stream.gid, stream.node = gid, endpoint.node

    def _retire(self, stream: SequenceStream) -> None:
        self.live.remove(stream)
        stream.retired = True
        self.retired.append(stream)
        self._dormant.append(stream)


# --- QoS between rclpy and rosbags ------------------------------------------------------------------
