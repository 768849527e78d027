# The learner's answer to one range reading: may the UAV move forward from here?
std_msgs/Header header          # stamp and frame of the reading answered
uint64 step                     # step of the reading answered
bool veto                       # true: forward is forbidden
float32 collision_probability   # the model's probability; NaN when the model was not asked
bool known                      # the event (window + speed) was in the learner's memory
uint8 speed                     # cells per forward move the answer is for: the run's speed
