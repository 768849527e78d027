"""The settings of a learning run beside the model's and the training's (``model.ModelConfig``,
``training.TrainingConfig``): the learner node's parameters, and the ``stack`` and ``experiment`` options made
from them. No torch import: ``stack`` makes its options from them."""

from uav_grid_sim.settings import Setting

SEED = Setting("seed", 0, "seed of the weight initialisation and batch order", low=0, high=2**31 - 1)
ITERATIONS = Setting("iterations", 0, "after this many iterations the learner stops resetting the world, so the run "
                     "ends there (0: never)", low=0, high=1_000_000, runtime=True)
CHECKPOINT_DIR = Setting("checkpoint_dir", "learner_checkpoint", "the learner's folder: checkpoint.pt after every "
                         "training phase (a run resumes from it), model.pt and memory.npz when saved")
FRESH = Setting("fresh", False, "start over: an existing checkpoint.pt is moved aside, never deleted")
UAV_TIMEOUT = Setting("uav_timeout", 10.0, "seconds a fleet's round waits for a UAV that sent nothing since its last "
                      "answer before going on without it (the controllers' veto_timeout must be longer)",
                      low=0.001, high=3600.0)
RUN_ITERATIONS = Setting("iterations", 50, "iterations to learn; one iteration is one collision learnt at each speed "
                         "1, 2, 3", low=1, high=1_000_000)
