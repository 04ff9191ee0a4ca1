"""`ff console`: the operator console, in this process (the node ``ff_console`` and its Foxglove server).

    ff console [--host 127.0.0.1] [--port 8080] [--expose [NAME,...] --token T]
               [--foxglove-port 8765 [--foxglove-teleop] | --no-foxglove] [--ros-args ...]

Prints ``ff console: open <URL>`` once the page is served; Ctrl-C stops it. Serving to the network
(``--host`` not loopback) needs ``--expose`` and then a token (``--token``, or one generated and printed
in the URL); the page answers only requests naming it (the bound address, or the NAMEs given to
``--expose``: the names and addresses the operator's browser reaches this machine by). Foxglove clients
are view-only unless ``--foxglove-teleop``. The flags set the node's parameters; any other parameter
goes after ``--ros-args``.
"""

import argparse


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "console",
        help="the operator console in a browser (3D scene, panels, keyboard/gamepad) and the Foxglove server",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--host", default=None, help="address to serve the page on (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=None, help="port of the page (default 8080; 0: any free)")
    parser.add_argument(
        "--expose",
        nargs="?",
        const="",
        default=None,
        metavar="NAME,...",
        help="allow a non-loopback --host (needs a token); NAMEs: the host names or addresses the page is "
        "reached by besides --host",
    )
    parser.add_argument("--token", default=None, help="token the page must present (?token=...)")
    parser.add_argument(
        "--foxglove-port", type=int, default=None, help="Foxglove WebSocket port (default 8765)"
    )
    parser.add_argument("--no-foxglove", action="store_true", help="do not start the Foxglove server")
    parser.add_argument(
        "--foxglove-teleop",
        action="store_true",
        help="let Foxglove clients command the arm (its server checks no Origin: any page in a local "
        "browser could then too)",
    )
    parser.add_argument("ros_args", nargs=argparse.REMAINDER, help="--ros-args ... for the node")
    parser.set_defaults(func=run)


def node_arguments(args) -> list[str]:
    """The ROS command line of the node for the flags given (flags left out keep the parameter's value)."""
    values = {
        "host": args.host,
        "port": args.port,
        "expose": "true" if args.expose is not None else None,
        "host_names": args.expose or None,
        "token": args.token,
        "foxglove_port": args.foxglove_port,
        "foxglove": "false" if args.no_foxglove else None,
        "foxglove_teleop": "true" if args.foxglove_teleop else None,
    }
    extra = list(args.ros_args)
    if extra and extra[0] == "--ros-args":
        extra = extra[1:]
    parameters = [
        item for name, value in values.items() if value is not None for item in ("-p", f"{name}:={value}")
    ]
    return ["ff_console", "--ros-args", *parameters, *extra]


def run(args) -> int:
    from ff_console.nodes.console_node import main

    main(node_arguments(args))
    return 0
