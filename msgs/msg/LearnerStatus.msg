uint8 PHASE_GATHERING=0
uint8 PHASE_TRAINING=1

std_msgs/Header header          # stamp: the learner's clock (simulated time under use_sim_time)
uint8 phase
uint32 iteration                # iteration of the last collision learnt (one collision at each speed)
uint32 collisions               # collisions learnt
uint8 speed                     # cells per forward move of the current run (schedule 1 -> 2 -> 3)
bool finished                   # its iterations are learnt: it resets the world no more, the run ends here
uint32 safe_events              # memory size, by label
uint32 collision_events
uint32 contradicted_events      # events met with both outcomes: with any, an event does not decide its outcome
uint32 vetoes_tested            # forward moves its veto let through as tests (no collision backed the veto)
uint32 tests_collided           # of those, the ones that collided (the veto was right)
float32 last_loss               # of the last training phase; NaN before the first
float32 last_training_seconds
# On the all-events test set after the last training phase (0 before the first); its labels are the truth only
# where an event decides its outcome (no movers, exact readings):
float32 precision
float32 recall
float32 accuracy
uint32 misclassified
