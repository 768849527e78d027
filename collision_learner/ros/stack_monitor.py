"""What the stack's own node does: it follows ``learner/status``, prints a line per collision learnt (and,
with none for a while, what the learner is doing), asks the learner to save at the end, and prints the best
metrics next to the paper's Table I or, in a world whose events do not decide their outcome (movers, noise), the
world's yardstick: the saved model judged against the truth of the world the parameters file describes."""

import time

from std_srvs.srv import Trigger
from uav_collision_msgs.msg import LearnerStatus

from collision_learner.evaluation.report import table_one, table_one_markdown, yardstick_line
from uav_collision_common.endpoints import client, subscription

SAVE_WAIT_SECONDS = 5
SAVE_ANSWER_SECONDS = 30


class StackMonitor:
    def __init__(self, node, progress_every: float, world=None):
        """``world``: the stack's world (``world.world_of_parameters``), to judge the model by in the end."""
        self.node, self.progress_every, self.world = node, progress_every, world
        self.decided = world is None or world.events_decide_outcomes
        self.started = self.line_at = time.monotonic()
        self.records = []                 # one per training phase: iteration, collisions, metrics
        self.learnt = self.safe_events = 0
        self.status = None
        self.status_topic = subscription(node, "learner/status", self.on_status).topic_name
        self.save_client = client(node, "learner/save")

    def on_status(self, status: LearnerStatus) -> None:
        """Each training phase ends with a gathering status for its collision count: one record each (a
        resumed learner's first status stands for the phases before the restart)."""
        self.status = status
        if status.collisions <= self.learnt or status.phase != LearnerStatus.PHASE_GATHERING:
            return
        self.learnt = status.collisions
        self.records.append({"iteration": status.iteration, "collisions": status.collisions, "metrics": {
            "precision": status.precision, "recall": status.recall, "accuracy": status.accuracy,
            "misclassified": status.misclassified}})
        judged = (f"accuracy {100 * status.accuracy:.2f}%  misclassified {status.misclassified}" if self.decided else
                  f"{status.contradicted_events} met both ways  vetoes tested {status.vetoes_tested} "
                  f"({status.tests_collided} collided)")
        print(f"iteration {status.iteration:3d}  collisions {status.collisions:4d}  memory "
              f"{status.safe_events} safe / {status.collision_events} collision  {judged}  "
              f"({time.monotonic() - self.started:.0f} s)", flush=True)
        self.line_at, self.safe_events = time.monotonic(), status.safe_events

    def say_what_the_learner_does(self) -> None:
        """With no collision learnt for ``progress_every`` seconds: training, exploring, or meeting nothing new."""
        status, now = self.status, time.monotonic()
        if status is None or now - self.line_at < self.progress_every:
            return
        if status.phase == LearnerStatus.PHASE_TRAINING:
            doing = "training"
        elif status.safe_events > self.safe_events:
            doing = f"exploring: {status.safe_events - self.safe_events} new safe events"
        else:
            doing = ("no new event met: the UAV may be turning in place; watch it in Rerun or with "
                     "ros2 topic echo veto")
        print(f"no collision learnt in {now - self.line_at:.0f} s; {doing} ({now - self.started:.0f} s)", flush=True)
        self.line_at, self.safe_events = now, status.safe_events

    def save(self, executor) -> None:
        """The learner writes model.pt and memory.npz; its answer is printed."""
        if not self.save_client.wait_for_service(timeout_sec=SAVE_WAIT_SECONDS):
            return
        future = self.save_client.call_async(Trigger.Request())
        executor.spin_until_future_complete(future, timeout_sec=SAVE_ANSWER_SECONDS)
        if future.result() is not None:
            print(future.result().message)

    def print_summary(self, iterations: int, model_path=None) -> None:
        """The last phase's metrics and Table I of the run (of its first 50 iterations at most); where an event does
        not decide its outcome, the yardstick of the model at ``model_path`` (None: not judged) instead."""
        if not self.records:
            return
        if not self.decided:
            self._print_yardstick(model_path)
            return
        final = self.records[-1]["metrics"]
        print(f"\nafter iteration {self.records[-1]['iteration']}: precision {100 * final['precision']:.2f}%, "
              f"recall {100 * final['recall']:.2f}%, accuracy {100 * final['accuracy']:.2f}%, "
              f"{final['misclassified']} events of the test set misclassified\n")
        shown = min(iterations, 50)
        print(table_one_markdown(table_one([{"collisions": self.records}], shown), shown))

    def _print_yardstick(self, model_path) -> None:
        print(f"\nafter iteration {self.records[-1]['iteration']}: with movers or noisy readings an event does not "
              f"decide its outcome, so the test set's labels (Table I) mean nothing here")
        if model_path is None or not model_path.is_file():
            return
        # torch only now: the stack's own process runs beside the nodes, and stays light while they run
        from collision_learner.core.classifier import load_classifier
        from collision_learner.evaluation.truth import EVALUATION_STEPS, yardstick
        print(f"judging {model_path} against the world's truth: {EVALUATION_STEPS:,} steps from each speed beside "
              f"the ideal veto ...", flush=True)
        measured = yardstick(self.world, load_classifier(model_path), EVALUATION_STEPS, seed=0)
        print(yardstick_line(measured))
