# State of the ftop planner node (published latched on `status` at every change).

uint8 STATE_IDLE = 0       # nothing to plan yet (no POIs)
uint8 STATE_PLANNING = 1   # a plan is being computed
uint8 STATE_OK = 2         # the last request succeeded; its trajectory is published
uint8 STATE_FAILED = 3     # the last request failed (message says why); the previous
                           # trajectory, if any, stays published

# stamp: time of this status.
std_msgs/Header header

# One of the STATE_ constants.
uint8 state

# Human-readable detail: what is being planned, or why planning failed.
string message

# Number of the replanning request this status refers to (increasing from 1; 0 = none).
uint64 request_id

# Of the currently published trajectory (0 if none yet): its id, loop period (s) and worst
# predicted steady-state peak variance (the bound).
uint64 trajectory_id
float64 loop_time
float64 worst_bound

# Wall time of the last finished planning attempt (successful or not), s.
float64 planning_time
