"""numpy <-> message conversions of the ff suite's interfaces (:mod:`ff_msgs_py.convert`).

Its directory, src/ff_msgs_py, is the ROS package ``ff_msgs``: the interfaces (msg, srv, action, imported
as ``ff_msgs``) and this Python package beside them.
"""
