"""Who publishes vetoes: the names the watch warns of, without DDS."""

import pytest

pytest.importorskip("rclpy")
from collision_learner.ros.publisher_watch import UNNAMED_PATIENCE_SECONDS, strangers_among  # noqa: E402

LEARNER = {"/learner"}
UNNAMED = "/_NODE_NAME_UNKNOWN_"


def test_a_publisher_whose_name_the_graph_does_not_know_yet_is_warned_of_only_once_it_stays_so():
    assert strangers_among({"/learner", UNNAMED}, LEARNER, unnamed_for=0.0) == []
    assert strangers_among({"/learner", UNNAMED}, LEARNER, unnamed_for=UNNAMED_PATIENCE_SECONDS) == [UNNAMED]


def test_a_named_stranger_is_warned_of_at_once():
    assert strangers_among({"/learner", "/intruder", UNNAMED}, LEARNER, unnamed_for=0.0) == ["/intruder"]
    assert strangers_among(LEARNER, LEARNER, unnamed_for=0.0) == []
