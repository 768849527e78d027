# A forward move that hit an obstacle or left the grid. The UAV stays where it was and the world
# ignores motion commands until it is reset.
std_msgs/Header header           # stamp: simulated time of the step (step * 0.1 s); frame: the UAV body
uint64 step                      # world step at which the collision happened
int32 x                          # cell the UAV stayed in
int32 y
uint8 heading                    # 0 E, 1 NE, 2 N, 3 NW, 4 W, 5 SW, 6 S, 7 SE (counter-clockwise)
uint8 speed                      # cells per step of the colliding move, 1..3
