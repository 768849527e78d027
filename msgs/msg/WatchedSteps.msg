# The steps a learner answered since its last message, and the collisions among them, for watchers (rerun_viz):
# one message about every 0.1 s in place of each step's range, odom and veto, which cost a watcher ~100 us of
# CPU each on the stack's critical path. Steps and collisions are in the order the learner took them.
std_msgs/Header header           # stamp: when the batch was sent
uint64[] steps                   # each step answered
int32[] x                        # its pose, in cells
int32[] y
uint8[] heading                  # 0 E, 1 NE, 2 N, ... (counter-clockwise)
uint16[] readings                # its readings in cells, each step's sensors in the learner's order in turn
float32[] collision_probability  # the veto's at the run's speed; NaN where the model did not judge it
uint32[] collision_after         # each collision comes after this many of the batch's steps
CollisionEvent[] collisions      # grid_sim's, as the learner received them
