"""Nothing a node sent is lost at its stop. With Fast DDS, a subscriber that has not yet read a message when the
publisher's process ends never gets it (the message stays in the publisher's shared memory), so a stopping node
waits, briefly, until its subscribers have acknowledged what it sent. Its writers ask for that acknowledgement
every 50 ms instead of Fast DDS's 3 s, so the wait is short (docs/design-notes.md)."""

import os
import time
from pathlib import Path

from rclpy.duration import Duration

PROFILES = Path(__file__).with_name("fastdds_profiles.xml")
PROFILES_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"
ACKNOWLEDGE_WAIT_SECONDS = 2.0    # a subscriber killed without a word never acknowledges: the stop goes on after


def use_prompt_heartbeats() -> None:
    """Before ``rclpy.init``: this package's Fast DDS profile, unless the user names a profile of their own."""
    os.environ.setdefault(PROFILES_VARIABLE, str(PROFILES))


def deliver_what_was_sent(node, budget: float = ACKNOWLEDGE_WAIT_SECONDS) -> None:
    """Waits until every subscriber has acknowledged what ``node``'s reliable publishers sent, at most ``budget``
    seconds in all, and logs the topics still unacknowledged then. What the node's ``outbox``
    (``matching.MatchedOutbox``) still holds for a subscriber not yet matched is sent first."""
    outbox = getattr(node, "outbox", None)
    if outbox is not None:
        outbox.release()
    deadline = time.monotonic() + budget
    unacknowledged = []
    for publisher in node.publishers:
        remaining = max(0.0, deadline - time.monotonic())
        if not publisher.wait_for_all_acked(Duration(nanoseconds=int(remaining * 1e9))):
            unacknowledged.append(publisher.topic_name)
    if unacknowledged:
        node.get_logger().info(f"stopping though a subscriber did not acknowledge, within {budget} s, what was sent "
                               f"on {', '.join(unacknowledged)}")
