"""Flight records (rosbag2 directories, MCAP storage) and the mission report computed from one.

- :mod:`.topics`: the one list of a mission's topics (names, types, how they are published).
- :mod:`.writer`: writing serialised messages into a record (rosbags), definitions embedded.
- :mod:`.bag`: reading any rosbag2 record by its embedded definitions; :class:`RecordError`.
- :mod:`.mission`: the :class:`~ftop_core.evaluation.mission.MissionRecord` of a record, and
  its report (``ftop report``, the demo's report).
"""
