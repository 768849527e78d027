"""``SinkNode``: a node that only takes messages in (the viewer, the recorder), and takes in what has already
arrived before it stops: the stack stops them last, once nothing more is published, and one that lags behind
the run would otherwise lose its end."""

import time

import rclpy
from rclpy.node import Node

from uav_collision_common.duplicates import claim_name

QUIET_SECONDS = 0.5           # nothing for this long after a stop: everything that was sent is in
DRAIN_LIMIT_SECONDS = 5.0     # within the stack's 10 s before it kills a node that does not stop


class SinkNode(Node):
    """At its stop it also takes what its subscriptions still hold: in a CI run the recorder's range, veto and
    collision subscriptions got nothing more after a burst while its odom went on, and the rest of the run was
    missing from the bag (docs/faults.md)."""

    def __init__(self, name: str):
        super().__init__(name)
        claim_name(self)
        self.last_heard = time.monotonic()

    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        def heard(message):
            self.last_heard = time.monotonic()
            callback(message)
        return super().create_subscription(msg_type, topic, heard, qos_profile, **kwargs)

    def drain(self, executor) -> None:
        """Spins until nothing has come for ``QUIET_SECONDS`` since the stop (at most ``DRAIN_LIMIT_SECONDS``)."""
        stopped = time.monotonic()
        while rclpy.ok() and time.monotonic() - stopped < DRAIN_LIMIT_SECONDS \
                and time.monotonic() - max(stopped, self.last_heard) < QUIET_SECONDS:
            executor.spin_once(timeout_sec=0.05)
        self.take_what_is_queued()

    def take_what_is_queued(self) -> None:
        """What every subscription still holds, to its callback in the order it arrived (ties in the order
        taken)."""
        queued = []
        for subscription in self.subscriptions:
            with subscription.handle:
                while (taken := subscription.handle.take_message(subscription.msg_type, subscription.raw)) is not None:
                    message, info = taken
                    queued.append((info["received_timestamp"], len(queued), subscription, message))
        for _, _, subscription, message in sorted(queued, key=lambda entry: entry[:2]):
            subscription.callback(message)
