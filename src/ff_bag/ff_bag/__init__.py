"""ff_bag: rosbag2-compatible MCAP bags (metadata.yaml + ``<name>_0.mcap``, ``<name>_1.mcap``, ... when
split) for the ff suite.

Writer, reader, info and recover need only ``mcap``, ``zstandard``, ``lz4`` and ``yaml``
(:mod:`ff_bag.writer`, :mod:`ff_bag.reader`, :mod:`ff_bag.info`, :mod:`ff_bag.recover`); the recorder,
the player and :mod:`ff_bag.messages` (messages decoded into their classes) need rclpy. The ``ff record``,
``ff play`` and ``ff bag`` subcommands register from :mod:`ff_bag.cli`.
"""
