"""``ManagedNode``: a ROS 2 managed (lifecycle) node in Nav2's shape. Its parameters are declared when it is
made, so ``ros2 param`` sees them while it is unconfigured; ``configure()`` builds what it works with and every
endpoint, so an unconfigured node publishes nothing; active, it works; inactive, its inputs and timers are
ignored and its publishers silent; cleanup and shutdown take down what configure built. With ``autostart`` (its
default) it brings itself up at start; the stack and the launch file start it without and bring it up
themselves, as Nav2's lifecycle manager does."""

import traceback

from rclpy._rclpy_pybind11 import RCLError
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

from uav_collision_common.duplicates import claim_name
from uav_collision_common.parameters import declare
from uav_grid_sim.settings import Setting

AUTOSTART = Setting("autostart", True, "configure and activate at start; false waits unconfigured for a lifecycle "
                    "manager (the stack, the launch file, ros2 lifecycle set)")
TAKE_DOWN = (("publishers", "destroy_lifecycle_publisher"), ("subscriptions", "destroy_subscription"),
             ("services", "destroy_service"), ("clients", "destroy_client"), ("timers", "destroy_timer"))


class ManagedNode(LifecycleNode):
    """Subclasses give ``configure()`` (ValueError or OSError: the transition fails and says why) and may give
    ``release()``, called before cleanup or shutdown takes the endpoints down."""

    def __init__(self, name: str, **kwargs):
        super().__init__(name, **kwargs)
        claim_name(self)            # before anything else: a second one must do nothing
        self.active = self.configured = False
        self.configure_error = ""
        self._starting = False        # autostart: run_node says why a configure failed, in one line
        self.autostart = declare(self, AUTOSTART)
        self._before_configure = set()
        self._service_change_state.callback = self._refusing_unavailable(self._service_change_state.callback)

    def _refusing_unavailable(self, change_state):
        """rclpy raises on a transition its current state does not have (configure an inactive node), and the
        exception ended the node: it is refused instead, with success false, as rclcpp answers."""
        def answer(request, response):
            try:
                return change_state(request, response)
            except RCLError:
                self.get_logger().warning(f"refused transition {request.transition.id} {request.transition.label!r}:"
                                          f" not one of state {self._state_machine.current_state[1]}'s")
                response.success = False
                return response
        return answer

    def when_active(self, callback):
        """``callback``, run only while the node is active: a subscription's or timer's, dropped otherwise."""
        def gated(*args):
            if self.active:
                return callback(*args)
            return None
        return gated

    def start(self) -> None:
        """With ``autostart``, configure and activate now; a ValueError says why configuring failed."""
        if not self.autostart:
            self.get_logger().info("unconfigured: waiting for a lifecycle manager (ros2 lifecycle set "
                                   f"{self.get_fully_qualified_name()} configure, then activate)")
            return
        self._starting = True
        try:
            configured = self.trigger_configure() == TransitionCallbackReturn.SUCCESS
        finally:
            self._starting = False
        if not configured:
            raise ValueError(self.configure_error)
        self.trigger_activate()

    def release(self) -> None:
        """What must end before the endpoints go (a worker thread); nothing by default."""

    def on_configure(self, state) -> TransitionCallbackReturn:
        self._before_configure = self._endpoints()
        try:
            self.configure()
        except (ValueError, OSError) as error:
            self.configure_error = str(error)
            if not self._starting:
                self.get_logger().error(f"cannot configure: {error}")
            self._take_down()
            return TransitionCallbackReturn.FAILURE
        except Exception:         # a defect: rclpy would swallow it into an ERROR transition without a word
            self.configure_error = traceback.format_exc()
            self.get_logger().error(f"cannot configure:\n{self.configure_error}")
            self._take_down()
            return TransitionCallbackReturn.ERROR
        self.configured = True
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        self.active = True
        return super().on_activate(state)      # the lifecycle publishers

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self.active = False
        return super().on_deactivate(state)

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        self._tear_down()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        if self.configured:
            self._tear_down()
        return TransitionCallbackReturn.SUCCESS

    def destroy_node(self) -> None:
        """However the process stops (Ctrl-C, SIGTERM, a finished stack), a configured node is shut down as a
        lifecycle manager would: ``release()`` runs first."""
        if self.configured:
            self.trigger_shutdown()
        super().destroy_node()

    def _endpoints(self) -> set:
        return {*self.publishers, *self.subscriptions, *self.services, *self.clients, *self.timers}

    def _tear_down(self) -> None:
        """Inputs ignored from now on (a shutdown may come while active), then ``release()``, then the endpoints."""
        self.active = False
        self.release()
        self._take_down()

    def _take_down(self) -> None:
        """Destroys what configure made (the node's own parameter and lifecycle services stay)."""
        for kind, destroy in TAKE_DOWN:
            for endpoint in set(getattr(self, kind)) - self._before_configure:
                getattr(self, destroy)(endpoint)
        self.configured = False
