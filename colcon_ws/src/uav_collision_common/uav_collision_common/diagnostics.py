"""``/diagnostics`` (diagnostic_msgs/DiagnosticArray), the ROS convention that rqt_robot_monitor and
diagnostic_aggregator read: each node reports its state once a second, on the steady clock (simulated time stands
still while the world waits, and that is when one wants to look)."""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from uav_collision_common.endpoints import publisher, steady_timer

PERIOD_SECONDS = 1.0
OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
MATCHED = "subscriptions matched on "      # then a topic: how many its publisher has matched, as DDS counts them
UNREPORTED = ("/rosout", "/parameter_events")


def matched_subscriptions(node) -> dict:
    """Each topic ``node`` publishes: how many subscriptions its publisher has matched. Where the ROS graph shows
    a subscriber, this says whether messages reach it yet (the graph may learn of it seconds earlier)."""
    return {MATCHED + out.topic_name: out.get_subscription_count() for out in node.publishers
            if out.topic_name not in UNREPORTED}


def matched_in(status: DiagnosticStatus) -> dict:
    """What ``matched_subscriptions`` reported in ``status``: {fully qualified topic: matched subscriptions}."""
    return {value.key.removeprefix(MATCHED): int(value.value) for value in status.values
            if value.key.startswith(MATCHED)}


def report_diagnostics(node, report) -> None:
    """Publishes ``report()`` every PERIOD_SECONDS: (level, message, {key: value}) for this node, named by its
    fully qualified name, and its publishers' matched subscriptions."""
    out = publisher(node, "/diagnostics")

    def publish() -> None:
        level, message, values = report()
        values = {**values, **matched_subscriptions(node)}
        status = DiagnosticStatus(level=level, name=node.get_fully_qualified_name(), message=message,
                                  hardware_id=node.get_name(),
                                  values=[KeyValue(key=key, value=str(value)) for key, value in values.items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = node.get_clock().now().to_msg()
        out.publish(array)

    steady_timer(node, PERIOD_SECONDS, publish)
