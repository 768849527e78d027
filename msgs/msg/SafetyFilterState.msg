# What safety_filter did with the last command it got, and why (as Nav2's CollisionMonitorState says what the
# collision monitor does).
std_msgs/Header header
uint8 PASSED = 0
uint8 HELD = 1          # waiting for a fresh judgement: the next reading's veto
uint8 DROPPED = 2
uint8 WOULD_DROP = 3    # monitor-only: passed, but it would have been dropped
uint8 action
string reason
uint64 step             # the reading it was judged against
bool enabled            # false: every command passes unjudged (the enable service)
bool monitor_only
uint64 passed           # commands passed so far
uint64 dropped
