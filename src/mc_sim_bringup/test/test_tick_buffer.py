"""TickBuffer: the recorder writes every per-tick topic up to one common tick, in tick
order, and names every tick a topic lacks."""

from __future__ import annotations

import random

import pytest

from mc_sim_bringup.tick_buffer import Hole, TickBuffer, common_tick

MS = 1_000_000
TOPICS = ["/clock", "/a", "/b"]


def _feed(buf: TickBuffer, topic: str, ticks) -> None:
    for k in ticks:
        buf.add(topic, k * MS, f"{topic}{k}".encode())


def test_release_stops_at_the_tick_every_topic_reached_and_is_tick_ordered():
    buf = TickBuffer(TOPICS, MS)
    buf.start(0)
    _feed(buf, "/clock", range(0, 11))
    _feed(buf, "/a", range(0, 301))  # far ahead of /clock: kept, not dropped
    _feed(buf, "/b", range(0, 5))
    out = buf.release()
    assert buf.horizon_ns == 4 * MS
    assert [(t // MS, topic) for t, topic, _ in out] == [(k, tp) for k in range(5) for tp in TOPICS]
    _feed(buf, "/clock", range(11, 301))
    _feed(buf, "/b", range(5, 301))
    out = buf.release()
    assert buf.horizon_ns == 300 * MS
    assert len(out) == 3 * 296 and not buf.pending() and not buf.problems()


def test_any_arrival_order_gives_the_same_bag():
    """Interleaving of the topics never changes what is written, only when."""
    ref = None
    for seed in range(20):
        rng = random.Random(seed)
        buf = TickBuffer(TOPICS, MS)
        streams = {tp: list(range(200)) for tp in TOPICS}
        out = []
        buf.start(0)
        while any(streams.values()):
            tp = rng.choice([t for t in TOPICS if streams[t]])
            _feed(buf, tp, [streams[tp].pop(0)])
            if rng.random() < 0.05:
                out += buf.release()
        out += buf.release()
        assert not buf.problems()
        ref = ref or out
        assert out == ref and len(out) == 600


def test_a_skipped_tick_is_a_hole_named_with_topic_and_ticks_and_the_rest_is_kept():
    buf = TickBuffer(TOPICS, MS)
    buf.start(0)
    _feed(buf, "/clock", range(0, 2000))
    _feed(buf, "/a", range(0, 2000))
    _feed(buf, "/b", [*range(0, 1505), *range(1570, 2000)])
    out = buf.release()
    assert buf.holes == [Hole("/b", 1505 * MS, 1569 * MS, MS)]
    assert buf.problems() == ["/b: 65 tick(s) missing, t = 1.505000 to 1.569000 s"]
    assert buf.horizon_ns == 1999 * MS
    assert sum(1 for _, tp, _ in out if tp == "/b") == 2000 - 65  # nothing else lost
    missing_first = TickBuffer(TOPICS, MS)
    missing_first.start(0)
    _feed(missing_first, "/a", [1])
    assert missing_first.problems() == ["/a: 1 tick(s) missing, t = 0.000000 s"]


def test_repeats_early_messages_and_old_history():
    buf = TickBuffer(TOPICS, MS)
    _feed(buf, "/a", [3, 4, 5])  # before the first /clock: held
    buf.add("/b", 4 * MS, b"b4")
    buf.start(4 * MS)  # a recorder that joined at t = 4 ms
    assert buf.before_start == 1  # /a 3 ms: older than the recording
    _feed(buf, "/clock", [4, 4, 5])  # a repeated /clock
    _feed(buf, "/a", [4, 5])  # sim_clock's resend: the participant answers again
    _feed(buf, "/b", [5])
    assert buf.repeats == 3
    assert [(t // MS, tp) for t, tp, _ in buf.release()] == [(4, "/clock"), (4, "/a"), (4, "/b"),
                                                            (5, "/clock"), (5, "/a"), (5, "/b")]
    assert not buf.problems()


def test_off_grid_stamps_are_reported_and_pending_is_counted():
    buf = TickBuffer(TOPICS, 2 * MS)
    buf.start(0)
    buf.add("/a", 3 * MS, b"x")  # a 1 ms publisher in a 2 ms recording
    assert buf.problems() == ["/a: message stamped t = 0.003000000 s, off the tick grid"]
    _feed(buf, "/clock", [0, 2, 4])
    _feed(buf, "/b", [0])
    assert buf.release() == [] and buf.pending() == {"/clock": (3, 4 * MS), "/b": (1, 0)}
    assert buf.discard_pending() == 4 and not buf.pending()


def test_bad_arguments():
    with pytest.raises(ValueError, match="comm_ns"):
        TickBuffer(TOPICS, 0)
    with pytest.raises(ValueError, match="distinct"):
        TickBuffer(["/a", "/a"], MS)


def test_common_tick_ignores_event_topics():
    assert common_tick([("/mc5/a", 5), ("/mc5/b", 3), ("/mc5/process/events", 1)]) == 3
    assert common_tick([("/diagnostics", 1)]) == -1


def test_a_second_different_message_for_a_tick_is_a_conflict():
    """Repeats (sim_clock's resend: the same bytes) pass; a different message for a tick
    already received is reported, and the bag keeps the first."""
    buf = TickBuffer(TOPICS, MS)
    buf.start(0)
    _feed(buf, "/a", [0, 1, 2])
    _feed(buf, "/a", [1, 2])  # the same bytes again
    assert not buf.problems() and buf.repeats == 2
    buf.add("/a", 2 * MS, b"someone else's")
    assert buf.problems() == ["/a: a second, different message for the tick at t = 0.002000 s"]
    _feed(buf, "/clock", [0, 1, 2])
    _feed(buf, "/b", [0, 1, 2])
    assert [d for t, tp, d in buf.release() if tp == "/a"] == [b"/a0", b"/a1", b"/a2"]
