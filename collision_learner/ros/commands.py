"""A command as the controllers send it: a Twist, or a TwistStamped stamped now (``use_stamped``)."""

from uav_grid_sim.wire import fill_command


def command_message(node, publisher, command, cell_size: float, stamped: bool):
    """``command`` in a new message of ``publisher``'s type, stamped with ``node``'s clock when it has a header."""
    message = fill_command(publisher.msg_type(), command, cell_size, stamped)
    if stamped:
        message.header.stamp = node.get_clock().now().to_msg()
    return message
