"""MAVLink layer (pymavlink only, no ROS): frames, protocol constants, setpoints, autopilots.

- :mod:`.frames`: ENU (ROS, ftop) <-> NED (MAVLink) for positions, velocities, accelerations,
  yaw and yaw rate; the only place where the conversion is written.
- :mod:`.protocol`: the numbers both ends of the link agree on (type masks, frames, modes,
  the limit parameters of each autopilot flavour).
- :mod:`.endpoints`: the vehicle side of a link (udpout / udpin / tcpin), for the simulated
  vehicle.
"""
