"""``MatchedOutbox``: what a node publishes, held back while a subscriber the ROS graph shows has not matched the
publisher yet. The graph learns of a subscription before DDS has matched it with every publisher, and under load
the gap lasts long enough for a viewer to miss a run's first steps (docs/design-notes.md). A subscriber that never
matches (one asking a QoS the publisher cannot give) is waited for once, ``patience`` seconds, then named in a
warning and not waited for again. The graph is looked at once per ``CHECK_SECONDS`` at most, since looking costs
about as much as publishing."""

import copy
import time

from uav_collision_common.endpoints import steady_timer

MATCH_PATIENCE_SECONDS = 2.0
RETRY_SECONDS = 0.01
CHECK_SECONDS = 0.02


def other_types(node, publisher) -> str:
    """The subscribers of ``publisher``'s topic that take another message type, which DDS never matches with it (a
    ``use_stamped`` set on one side only), named; "" where there are none."""
    ours = f"{publisher.msg_type.__module__.split('.')[0]}/msg/{publisher.msg_type.__name__}"
    theirs = {info.topic_type for info in node.get_subscriptions_info_by_topic(publisher.topic_name)} - {ours}
    if not theirs:
        return ""
    return (f"a subscriber of {publisher.topic_name} takes {', '.join(sorted(theirs))} where this node publishes "
            f"{ours}: set use_stamped alike on both sides")


class MatchedOutbox:
    def __init__(self, node, publishers: list, patience: float = MATCH_PATIENCE_SECONDS):
        self.node, self.publishers, self.patience = node, publishers, patience
        self._held = []                  # batches of (publisher, message), oldest first
        self._deadline = None
        self._given_up = {}              # topic: the graph's subscriber count it stopped waiting at
        self._matched_at = None          # when every subscriber was last seen matched
        self._retry = steady_timer(node, RETRY_SECONDS, self._flush, autostart=False)

    @property
    def waiting(self) -> bool:
        return bool(self._held)

    def send(self, messages: list) -> None:
        """``messages``: (publisher, message) pairs, published now in that order if every subscriber has matched,
        else copied (a node may reuse its message objects) and published, after anything held before, once they
        have."""
        if not self._held and (self._seen_matched_lately() or not self._unmatched()):
            for publisher, message in messages:
                publisher.publish(message)
            return
        self._held.append([(publisher, copy.deepcopy(message)) for publisher, message in messages])
        self._flush()

    def _seen_matched_lately(self) -> bool:
        return self._matched_at is not None and time.monotonic() - self._matched_at < CHECK_SECONDS

    def _unmatched(self) -> dict:
        """The topics with a subscriber in the graph that has not matched its publisher, and is not given up on: the
        graph's subscriber count of each."""
        topics = {}
        for publisher in self.publishers:
            topic = publisher.topic_name
            shown, given_up = self.node.count_subscribers(topic), self._given_up.get(topic)
            if given_up is not None and shown < given_up:
                self._given_up[topic] = given_up = shown         # one left: one that comes later is waited for
            if shown > publisher.get_subscription_count() and (given_up is None or shown > given_up):
                topics[topic] = shown
        if not topics:
            self._matched_at = time.monotonic()
        return topics

    def _flush(self) -> None:
        unmatched = self._unmatched()
        now = time.monotonic()
        if unmatched:
            if self._deadline is None:
                self._deadline = now + self.patience
                self._retry.reset()
            if now < self._deadline:
                return
            self._given_up.update(unmatched)
            self.node.get_logger().warning(
                f"publishing though a subscriber of {', '.join(unmatched)} shown in the ROS graph has not matched "
                f"within {self.patience} s ({self._why_unmatched(unmatched)}); it is not waited for again")
        self.release()

    def _why_unmatched(self, topics) -> str:
        return next((why for why in (other_types(self.node, publisher) for publisher in self.publishers
                                     if publisher.topic_name in topics) if why),
                    "it may ask a QoS these publishers cannot give")

    def release(self) -> None:
        """What is held, published now: once every subscriber has matched, after ``patience``, or at the stop."""
        self._retry.cancel()
        self._deadline = None
        held, self._held = self._held, []
        for batch in held:
            for publisher, message in batch:
                publisher.publish(message)
