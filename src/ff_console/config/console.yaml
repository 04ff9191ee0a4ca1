# Overrides of console_node's parameters for the suite's launch files. The defaults, meanings, units and bounds
# live in one place, the dataclasses the node's parameters are derived from (ff_console.nodes.console_node.CONFIGS); see them with
# `ff params ff_console console_node` (or `ros2 param describe`); `ff console --host/--port/--expose/--token/--foxglove-port`
# set the first ones. Add a key here only to run with another value.
/**:
  ros__parameters: {}
