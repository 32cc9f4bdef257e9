"""Simulation: the quadrotor model, flights of plans, and the simulated MAVLink vehicle.

- :mod:`.quadrotor`, :mod:`.simulate`: the paper's vehicle and flights of plans.
- :mod:`.sitl_vehicle`: a stand-in for an autopilot SITL (ArduCopter GUIDED / PX4 OFFBOARD
  behaviour over MAVLink) flying that vehicle; :mod:`.autopilot` (the decisions),
  :mod:`.shaping` (the autopilot's input shaping), :mod:`.parameters` (its parameters),
  :mod:`.sitl_runner` (real time over UDP/TCP).
"""
