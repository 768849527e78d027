# The learner's answer to one range reading: may the UAV move forward from here, and at which speeds?
std_msgs/Header header          # stamp and frame of the reading answered
uint64 step                     # step of the reading answered
bool veto                       # true: forward at `speed` is forbidden
float32 collision_probability   # the model's probability for the event at `speed`; NaN when the model was not asked
bool judged                     # the model judged the event at `speed` (one it was trained on); false: explored,
                                # or no answer yet (the window still fills, or a phase trains), which vetoes
bool known                      # the event (window + speed) was in the learner's memory
uint8 speed                     # cells per forward move `veto` is for: the run's speed
# The same answer for the same window at every speed 1, 2, 3 (index speed - 1), for a controller that chooses
# its own speed (safety_filter); empty while there is no window.
bool[] veto_at_speed
float32[] probability_at_speed
bool[] judged_at_speed
