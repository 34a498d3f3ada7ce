"""The QoS and parameter helpers of the recorder and player nodes (no processes started)."""

from __future__ import annotations

import pytest
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import QosDurability, QosHistory, QosReliability, QosTime

from dlr_hand_control.bag_player import PlayerConfigError, parse_remaps, publisher_qos
from dlr_hand_control.bag_recorder import subscription_qos, to_bag_qos

STATE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
BEST_EFFORT = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)


def test_offered_qos_is_stored_as_rosbags_qos() -> None:
    profile = QoSProfile(depth=7, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         deadline=Duration(seconds=1, nanoseconds=5))
    stored = to_bag_qos(profile)
    assert stored.history == QosHistory.KEEP_LAST
    assert stored.depth == 7
    assert stored.reliability == QosReliability.RELIABLE
    assert stored.durability == QosDurability.TRANSIENT_LOCAL
    assert stored.deadline == QosTime(1, 5)


def test_subscription_qos_is_compatible_with_every_publisher() -> None:
    assert subscription_qos([STATE_QOS], 1000).reliability == ReliabilityPolicy.RELIABLE
    mixed = subscription_qos([STATE_QOS, BEST_EFFORT], 1000)
    assert mixed.reliability == ReliabilityPolicy.BEST_EFFORT
    assert mixed.depth == 1000
    assert mixed.history == HistoryPolicy.KEEP_LAST
    assert subscription_qos([LATCHED_QOS], 10).durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert subscription_qos([LATCHED_QOS, STATE_QOS], 10).durability == (
        DurabilityPolicy.VOLATILE)


def test_player_replays_with_the_recorded_qos() -> None:
    latched = publisher_qos([to_bag_qos(LATCHED_QOS)])
    assert latched.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert latched.reliability == ReliabilityPolicy.RELIABLE
    assert latched.depth == 1
    mixed = publisher_qos([to_bag_qos(STATE_QOS), to_bag_qos(BEST_EFFORT)])
    assert mixed.reliability == ReliabilityPolicy.BEST_EFFORT
    assert mixed.depth == 10
    default = publisher_qos([])
    assert default.reliability == ReliabilityPolicy.RELIABLE
    assert default.durability == DurabilityPolicy.VOLATILE


def test_remaps() -> None:
    assert parse_remaps(['/a:=/b', '/glove/joint_states:=/replay']) == {
        '/a': '/b', '/glove/joint_states': '/replay'}
    for bad in ('glove', '/a:=b', 'a:=/b', '/a=/b'):
        with pytest.raises(PlayerConfigError, match='/from:=/to'):
            parse_remaps([bad])
