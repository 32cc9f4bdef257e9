# State of the ftop planner node (published latched on `status` at every change, and while
# planning with the progress of the running plan, at most 5 times a second).
#
# Requests: every input the node receives gets the next request_id (from 1), whether it is
# accepted or rejected: a PoiArray on `pois`, a new `problem_file`, a change of other planning
# parameters, a call of the `replan` service, new `vehicle_limits`. A client matches a status to
# what it sent by request_id (the `replan` service answers with it) or, for a PoiArray, by
# input_stamp (= the array's header.stamp). A rejected input gets a STATE_FAILED status of its
# own, with its request_id. A status STATE_OK with request_id N means: trajectory_id was planned
# from every accepted input up to and including request N (older requests still queued when a
# plan started are planned together, the newest input winning).

uint8 STATE_IDLE = 0       # nothing to plan yet (no POIs)
uint8 STATE_PLANNING = 1   # a request is queued or being planned (stage and fraction say where)
uint8 STATE_OK = 2         # the request succeeded; its trajectory (trajectory_id) is published
uint8 STATE_FAILED = 3     # the request failed or its input was rejected (message says why); the
                           # previous trajectory, if any, stays published

# Sources of a limit (the *_source fields): "parameter" (the node's parameter was set, on the
# command line, in a parameter file or at run time), "file" (the `vehicle` / `sampling` section
# of problem_file), "default" (neither: the parameter's default), "vehicle" (the autopilot's
# limit on `vehicle_limits` is smaller, and use_vehicle_limits is true).
string SOURCE_PARAMETER = "parameter"
string SOURCE_FILE = "file"
string SOURCE_DEFAULT = "default"
string SOURCE_VEHICLE = "vehicle"

# stamp: time of this status (the node's clock: ROS time, so sim time with use_sim_time).
std_msgs/Header header

# One of the STATE_ constants.
uint8 state

# Human-readable detail: what is being planned, or why planning failed / the input was rejected.
string message

# Number of the request this status refers to (see above; 0 = none, e.g. the first idle status).
uint64 request_id

# Where that request came from: "pois", "problem_file", "parameters", "replan",
# "vehicle_limits", "tracker" (the tracker refused the published trajectory: replanned once
# within the limits its state names), "zones" (an ftop_msgs/Zones on `zones`) or "start-up".
string source

# For source "pois": header.stamp of the PoiArray (lets a client match a rejection to its
# message); zero otherwise.
builtin_interfaces/Time input_stamp

# Progress of the running request (STATE_PLANNING): the stage ("queued", "loading",
# "validating", then the optimiser's stages such as "tour", "observations", "regions", "bound",
# then "waiting for /clock" (use_sim_time before the first /clock: nothing is published with a
# zero stamp), "transition") and the fraction of that stage done, 0..1. For STATE_FAILED, the stage at
# which it failed; empty for STATE_IDLE and STATE_OK.
string stage
float64 fraction

# Of the currently published trajectory (0 if none yet): its id, loop period (s) and worst
# predicted steady-state peak variance (the bound).
uint64 trajectory_id
float64 loop_time
float64 worst_bound

# Wall time of the last finished planning attempt (successful or not), s.
float64 planning_time

# The limits the request is (or was) planned with, and where each came from (SOURCE_*): speed
# m/s, acceleration m/s^2, jerk m/s^3 (0 = no jerk limit), flight altitude m, sampling rate Hz.
# For a rejected input (no planning), those of the published trajectory (zeros if none).
float64 v_max
string v_max_source
float64 a_max
string a_max_source
float64 j_max
string j_max_source
float64 altitude
string altitude_source
float64 sampling_rate
string sampling_rate_source

# Link speeds of the published trajectory, m/s: cruise_speed is the fastest link speed (at most
# v_max; lower when slower links gave a better bound), slowest_link_speed the slowest.
# slower_cruise is true when some links are flown slower because the region they lead into or
# out of was infeasible at their speed (the slower-cruise fallback, applied per link);
# slower_cruise_reason then names those POIs, their link speeds and why.
float64 cruise_speed
float64 slowest_link_speed
bool slower_cruise
string slower_cruise_reason

# Where the published trajectory's transition starts (the planner follows the tracker's
# `state`: a transition starts only from a trajectory the vehicle is flying). transition_from_id
# is the id of the trajectory the transition leaves (0: no transition: the first trajectory, or
# one the tracker joins by its own approach from the vehicle's measured state because no
# trajectory is being flown); transition_source says which and why, e.g. "trajectory 3
# (tracked)", "trajectory 3 (published; no tracker state)", "none: trajectory 3 is not being
# flown (tracker phase refused)".
uint64 transition_from_id
string transition_source

# Sorties (the problem has an endurance: the loop is flown one battery at a time from a base;
# see Trajectory.msg): sorties true, the exact bound over the whole mission cycle (cycle_bound,
# also the trajectory's max_variance) next to the continuous loop's (continuous_bound,
# = worst_bound of a plan without sorties), the cycle period, the flight time of one sortie and
# the passes of the loop per sortie. False and zeros without.
bool sorties
float64 cycle_bound
float64 continuous_bound
float64 cycle_period
float64 sortie_time
uint32 loop_passes
