# State of the ftop tracker node (published latched on `state` at every change and at 1 Hz).

uint8 PHASE_WAITING = 0     # link down, no fresh vehicle state, no trajectory, or the vehicle
                            # is not in the guided mode, armed and airborne (auto_start off)
uint8 PHASE_TAKING_OFF = 1  # auto_start: setting the mode, arming, taking off, climbing
uint8 PHASE_JOINING = 2     # flying an approach from the vehicle's state onto the trajectory
uint8 PHASE_TRACKING = 3    # flying the trajectory
uint8 PHASE_HOLDING = 4     # stopped and holding a point (no trajectory, or a stale one)
uint8 PHASE_REFUSED = 5     # the trajectory exceeds the autopilot's limits (see refused_*)
uint8 PHASE_PILOT = 6       # the mode was changed by someone else: the tracker stopped
                            # commanding and never requests the mode again
uint8 PHASE_EXITING = 7     # the on_exit action (hold or land) is running
# Sorties (a trajectory with has_mission, auto_start on): the end of a sortie and the base.
uint8 PHASE_RETURNING = 8   # leaving the trajectory early (the battery would not last the
                            # sortie with the reserve): an approach onto the hover point
uint8 PHASE_LANDING = 9     # the autopilot's landing mode descends onto the base
uint8 PHASE_LANDED = 10     # on the ground at the base, waiting for the vehicle to disarm
uint8 PHASE_AWAITING_SWAP = 11  # landed and disarmed: waiting for a fresh battery (the charge
                            # rising, or the battery_swapped service)
uint8 PHASE_SWAP_OVERDUE = 12   # no swap within the time limit: stays landed and disarmed
                            # (the battery_swapped service resumes); after a swap the phases
                            # are taking_off, then joining (the rejoin), then tracking

# stamp: time of this state (node clock); frame_id: the tracker's frame_id.
std_msgs/Header header

# MAVLink link to the vehicle: true while the vehicle's HEARTBEAT arrives.
bool link_up

# "ardupilot", "px4", or "" (not known yet).
string autopilot

# The vehicle's mode (e.g. GUIDED, OFFBOARD, AUTO.LOITER) and raw HEARTBEAT.custom_mode.
string mode
uint32 custom_mode

# HEARTBEAT.base_mode has MAV_MODE_FLAG_SAFETY_ARMED.
bool armed

# One of the PHASE_ constants, and its name (waiting, taking_off, joining, tracking, holding,
# refused, pilot, exiting, returning, landing, landed, awaiting_swap, swap_overdue).
uint8 phase
string phase_name

# Id of the trajectory being tracked (0 unless phase is PHASE_TRACKING).
uint64 trajectory_id

# What the tracker is doing or waiting for.
string message

# The last error (a refused command, a refused trajectory, ...); empty if none yet.
string last_error

# The last COMMAND_ACK outcome, e.g. "COMPONENT_ARM_DISARM: ACCEPTED": its MAV_CMD and its
# MAV_RESULT (255: no command yet, or no COMMAND_ACK after every retry).
string last_command
uint16 last_command_id
uint8 last_command_result

# While a trajectory is refused (or flown with limits_check = warn): per violated limit, the
# quantity ("speed", "acceleration", "lean", "jerk"), what the trajectory reaches and the
# autopilot's limit (SI: m/s, m/s^2, m/s^3; "lean" compares accelerations with g tan(angle)).
string[] refused_quantities
float64[] refused_values
float64[] refused_limits
string[] warning_quantities

# Id of the trajectory refused last (for its limits, see refused_*); 0 once a later trajectory
# was accepted. A planner that follows this state (planner_node) never starts a transition from
# a refused trajectory, and replans once within the refused_limits.
uint64 refused_trajectory_id

# ---- The MAVLink link's signing and the senders it ignores (tracker_node parameters
# ---- signing_key_file and vehicle_system_id; ftop_core/mavlink/link_guard.py).
# true: outgoing messages are signed and incoming ones without a valid signature are dropped;
# false: an unsigned link (no signing_key_file), which reads signed and unsigned messages.
bool link_signed
# Incoming messages dropped since start (signed links only): without a signature, with a
# signature that does not verify (another key, changed bytes), with a valid signature but an
# old timestamp (replayed).
uint64 dropped_unsigned
uint64 dropped_bad_signature
uint64 dropped_replayed
# Messages ignored since start because another sender than the vehicle sent them: another
# system id, or the vehicle's ids from another network address (a second vehicle answering on
# the same port, a spoofer). They never reach pose, odom or the tracker's decisions.
uint64 ignored_other_senders
# The vehicle the link listens to: its system id (0 until one is heard) and, on UDP, the
# address its messages come from ("HOST:PORT"; "" on TCP and serial links, or not yet known).
uint8 vehicle_system_id
string vehicle_address
# One line: signed or unsigned, what was dropped or ignored and why, the last such message
# (e.g. "signed; ignored 12 unsigned; last: COMMAND_LONG from system 1 component 1 at
# 127.0.0.1:40311: unsigned").
string link_security

# ---- The battery (SYS_STATUS, BATTERY_STATUS; ftop_core/mavlink/battery.py) and the sorties
# ---- (ftop_core/mavlink/sortie.py). NaN: not known.
# false until the vehicle sent SYS_STATUS or BATTERY_STATUS.
bool battery_known
# Voltage V, current A (positive: discharging), state of charge (fraction 0..1), charge used
# since the autopilot started or its monitor was reset (mAh).
float64 battery_voltage
float64 battery_current
float64 battery_remaining
float64 battery_consumed_mah
# The tracker's estimate from this flight's consumption: the rate (fraction of a full battery
# per s), the flight time until empty and until only the mission's reserve is left (s);
# battery_rate_measured false: the rate is the planned endurance's alone.
float64 battery_rate
float64 battery_flight_time
float64 battery_usable_time
bool battery_rate_measured
# Sortie being flown or waited for (1: the first; 0: no mission), battery swaps so far, early
# returns so far, the total delay the schedule was shifted by after late swaps (s), and the
# horizontal distance of the last landing to the base (m).
uint32 sortie
uint32 swaps
uint32 early_returns
float64 schedule_shift
float64 landing_error
