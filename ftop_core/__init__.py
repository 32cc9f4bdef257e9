"""ftop_core: the f-TOP planner as a pure Python library (no ROS imports)."""

__version__ = "0.1.0"
