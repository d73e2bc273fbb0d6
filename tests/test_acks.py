"""The link's age by acknowledged wheel commands (`virgort.transport.acks`) and the
pose's `ack` field on the wire."""

from __future__ import annotations

import pytest

from virgort.messages import Pose
from virgort.transport import codec
from virgort.transport.acks import CommandAcks


def test_a_plant_that_never_acknowledges_is_not_judged():
    a = CommandAcks(0.25)
    a.sent(1, 0.0)
    assert a.age(10.0) == 0.0 and a.ok(10.0)


@pytest.mark.parametrize(("sent", "acked", "now", "age"), [
    ([(1, 0.0), (2, 0.02)], [2], 0.1, 0.0),  # all acknowledged
    ([(1, 0.0), (2, 0.02), (3, 0.04)], [1], 0.1, 0.08),  # 2 and 3 on their way
    ([(1, 0.0), (2, 0.02)], [], 0.3, 0.3),  # echoing, but nothing of ours yet
    ([(1, 0.0), (2, 0.02)], [99], 0.3, 0.3),  # another runtime's seq acknowledges nothing
    ([(5, 0.0), (6, 0.02), (7, 0.04)], [6], 0.5, 0.46),  # 5 dropped on the way: 6 covers it
])
def test_age_is_the_oldest_unacknowledged_command(sent, acked, now, age):
    a = CommandAcks(0.25)
    a.acked(10_000, 0.0)  # the plant echoes (something not ours)
    for seq, t in sent:
        a.sent(seq, t)
    for seq in acked:
        a.acked(seq, 0.05)
    assert a.age(now) == pytest.approx(age)
    assert a.ok(now) is (age <= 0.25)


def test_a_slow_round_trip_stays_stale_between_acknowledgements():
    a = CommandAcks(0.25)
    a.sent(1, 0.0)
    a.sent(2, 0.05)
    a.acked(1, 0.3)  # 300 ms round trip
    assert a.age(0.31) == pytest.approx(0.26) and not a.ok(0.31)
    a.sent(3, 0.31)
    a.acked(2, 0.32)
    assert a.age(0.33) == pytest.approx(0.02)  # nothing old on its way...
    assert not a.ok(0.33)  # ...but the link is still that slow
    a.acked(3, 0.33)  # a fast one: fine again
    assert a.ok(0.34)


def test_only_the_newest_are_kept():
    a = CommandAcks(0.25, keep=3)
    a.acked(0, 0.0)
    for seq in range(1, 6):
        a.sent(seq, float(seq))
    assert a.age(6.0) == pytest.approx(3.0)  # 3, 4, 5 kept


def test_pose_ack_round_trip_and_absent():
    p = Pose(1.0, 7, 0.1, 0.2, 0.3, 0.01, 0.0)
    assert codec.decode_pose_ack(codec.encode_pose(p, 42)) == (p, 42)
    assert codec.decode_pose_ack(codec.encode_pose(p)) == (p, None)
    assert codec.decode_pose(codec.encode_pose(p, 42)) == p
    with pytest.raises(codec.DecodeError, match="ack"):
        codec.decode_pose_ack(b'{"t":1,"seq":1,"x":0,"y":0,"yaw":0,"ack":-1}')
