"""Per-tick alignment of a recording: what the bag recorder may write, and what it lacks.

Every per-tick topic of a lockstep graph carries one message per ``/clock`` tick, stamped
with the tick's time on the grid ``t0 + k comm_step``. The recorder receives the topics
on independent readers, so at any moment some topics are ahead of others. A
:class:`TickBuffer` holds what was received and releases it only up to the *horizon*:
the newest tick that every per-tick topic has reached. Everything released is written in
tick order (all topics of tick k before any of tick k+1), so the bag, a flushed chunk and
the prefix a hard kill leaves all end on one common tick.

Nothing is dropped on the grounds of its stamp except repeats (sim_clock sends an
incomplete tick again and the participants answer with the same messages) and history
older than the first ``/clock`` (a recorder that joined a running graph). A stamp that
skips ticks is a *hole*: it is recorded with topic and ticks (:attr:`TickBuffer.holes`),
the topic's later messages are still written, and the recorder fails the run. A stamp
off the tick grid (a foreign publisher, or a ``comm_step`` that differs from
sim_clock's) is reported the same way, and so is a second message for one of the last two
ticks that differs from the first (a publisher that is not the graph's; the bag keeps the
first, which is what the graph's nodes use too). Pure Python; no rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

from mc_sim_core.topics import EVENTS_TOPIC

NS = 1_000_000_000
#: exit code of a recorder whose bag lacks messages (a hole in a per-tick topic)
EXIT_INCOMPLETE = 5
#: topics published on events, not once per tick (name endings)
EVENT_TOPICS = (f"/{EVENTS_TOPIC}", "/diagnostics", "/diagnosis/events")


def is_tick_topic(topic: str) -> bool:
    """Whether ``topic`` carries one message per tick (every recorded topic but events)."""
    return not topic.endswith(EVENT_TOPICS)


@dataclass(frozen=True)
class Hole:
    """Ticks ``first_ns`` .. ``last_ns`` (inclusive, stamps in ns) missing on ``topic``."""

    topic: str
    first_ns: int
    last_ns: int
    comm_ns: int

    @property
    def ticks(self) -> int:
        return (self.last_ns - self.first_ns) // self.comm_ns + 1

    def __str__(self) -> str:
        span = (f"t = {self.first_ns / NS:.6f} s" if self.ticks == 1
                else f"t = {self.first_ns / NS:.6f} to {self.last_ns / NS:.6f} s")
        return f"{self.topic}: {self.ticks} tick(s) missing, {span}"


@dataclass(frozen=True)
class Conflict:
    """A second message of ``topic`` for the tick ``t_ns`` that differs from the first (a
    publisher that is not the graph's): the bag holds the first."""

    topic: str
    t_ns: int

    def __str__(self) -> str:
        return f"{self.topic}: a second, different message for the tick at t = {self.t_ns / NS:.6f} s"


@dataclass(frozen=True)
class OffGrid:
    """A message of ``topic`` stamped ``t_ns``, which is not a tick of the /clock grid."""

    topic: str
    t_ns: int

    def __str__(self) -> str:
        return f"{self.topic}: message stamped t = {self.t_ns / NS:.9f} s, off the tick grid"


class TickBuffer:
    """Messages of per-tick topics, released to the writer tick by tick.

    Args:
        topics: the per-tick topics (``/clock`` among them if it paces the recording).
        comm_ns: the tick period (sim_clock's ``comm_step``) in ns, > 0.
    """

    def __init__(self, topics: Sequence[str], comm_ns: int) -> None:
        if comm_ns <= 0:
            raise ValueError(f"comm_ns must be > 0, got {comm_ns}")
        if len(set(topics)) != len(topics) or not topics:
            raise ValueError(f"expected distinct topic names, got {list(topics)}")
        self.topics = list(topics)
        self.comm_ns = comm_ns
        self.t0_ns: int | None = None  # the first tick of the recording
        self.horizon_ns = -1  # every topic is released up to this stamp
        self.holes: list[Hole] = []
        self.off_grid: list[OffGrid] = []
        self.conflicts: list[Conflict] = []
        self.repeats = 0  # messages of a tick already received (sim_clock's resends)
        self.before_start = 0  # history older than t0 (not recorded)
        self._order = {t: i for i, t in enumerate(self.topics)}
        self._queue: dict[str, list[tuple[int, bytes]]] = {t: [] for t in self.topics}
        self._newest: dict[str, int] = {}  # newest stamp received per topic
        self._recent: dict[str, dict[int, bytes]] = {t: {} for t in self.topics}  # the last two ticks' bytes
        self._early: list[tuple[str, int, bytes]] = []  # received before t0 was known

    # --- input ------------------------------------------------------------------------
    def start(self, t0_ns: int) -> None:
        """Set the first tick (the first /clock received); replays what came before it."""
        if self.t0_ns is not None:
            return
        self.t0_ns = t0_ns
        early, self._early = self._early, []
        for topic, t_ns, data in early:
            self.add(topic, t_ns, data)

    def add(self, topic: str, t_ns: int, data: bytes) -> None:
        """Receive a message of ``topic`` stamped ``t_ns`` (messages of one topic in the order
        they were published)."""
        t0 = self.t0_ns
        if t0 is None:
            self._early.append((topic, t_ns, data))
            return
        if t_ns < t0:
            self.before_start += 1
            return
        newest = self._newest.get(topic, t0 - self.comm_ns)
        recent = self._recent[topic]
        if t_ns <= newest:
            if t_ns in recent and recent[t_ns] != data:
                self.conflicts.append(Conflict(topic, t_ns))
            self.repeats += 1
            return
        if (t_ns - t0) % self.comm_ns:
            self.off_grid.append(OffGrid(topic, t_ns))
            return
        if t_ns > newest + self.comm_ns:
            self.holes.append(Hole(topic, newest + self.comm_ns, t_ns - self.comm_ns, self.comm_ns))
        self._newest[topic] = t_ns
        self._queue[topic].append((t_ns, data))
        recent[t_ns] = data
        if len(recent) > 2:
            del recent[min(recent)]

    # --- output -----------------------------------------------------------------------
    def reached(self) -> int:
        """The newest tick every topic has reached (-1: some topic has none yet)."""
        if len(self._newest) < len(self.topics):
            return -1
        return min(self._newest.values())

    def release(self) -> list[tuple[int, str, bytes]]:
        """Everything up to the new horizon, in tick order, then topic order:
        ``[(t_ns, topic, data), ...]``. Advances :attr:`horizon_ns`."""
        horizon = self.reached()
        if horizon <= self.horizon_ns:
            return []
        self.horizon_ns = horizon
        out: list[tuple[int, int, str, bytes]] = []
        for topic, queue in self._queue.items():
            n = _count_upto(queue, horizon)
            if n:
                idx = self._order[topic]
                out.extend((t, idx, topic, d) for t, d in queue[:n])
                del queue[:n]
        out.sort(key=_tick_then_topic)
        return [(t, topic, d) for t, _, topic, d in out]

    def pending(self) -> dict[str, tuple[int, int]]:
        """Per topic with messages beyond the horizon: (count, newest stamp ns)."""
        return {t: (len(q), q[-1][0]) for t, q in self._queue.items() if q}

    def discard_pending(self) -> int:
        """Drop what lies beyond the horizon (ticks not every topic reached); the count."""
        n = sum(len(q) for q in self._queue.values())
        for q in self._queue.values():
            q.clear()
        n += len(self._early)
        self._early.clear()
        return n

    def problems(self) -> list[str]:
        """One line per hole, off-grid and conflicting message (empty: the recording is
        complete and every tick has one message per topic)."""
        return [str(p) for p in [*self.holes, *self.off_grid, *self.conflicts]]


def _count_upto(queue: list[tuple[int, bytes]], t_ns: int) -> int:
    """Number of leading entries of ``queue`` (ascending stamps) stamped at most ``t_ns``."""
    if not queue or queue[0][0] > t_ns:
        return 0
    if queue[-1][0] <= t_ns:
        return len(queue)
    lo, hi = 0, len(queue)
    while lo < hi:
        mid = (lo + hi) // 2
        if queue[mid][0] <= t_ns:
            lo = mid + 1
        else:
            hi = mid
    return lo


def _tick_then_topic(item: tuple[int, int, str, bytes]) -> tuple[int, int]:
    return item[0], item[1]


def common_tick(last_stamps: Iterable[tuple[str, int]]) -> int:
    """The newest tick every per-tick topic reached, from (topic, newest stamp) pairs
    (event topics ignored); -1 if there is none."""
    stamps = [t for topic, t in last_stamps if is_tick_topic(topic)]
    return min(stamps) if stamps else -1
