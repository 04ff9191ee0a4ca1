"""``ff record``, ``ff play`` and ``ff bag {info,recover}``: the shapes ``ros2 bag`` users know.

ROS is imported only by the subcommand that needs it, so ``ff bag info`` and ``ff bag recover``
work in any Python with the suite installed.
"""

import sys
import time
from pathlib import Path

from ff_bag.writer import COMPRESSION_LEVELS, COMPRESSIONS, DEFAULT_FLUSH_PERIOD, STORAGE_PRESETS

DEFAULT_CLOCK_RATE = 40.0  # Hz, rosbag2's default for --clock


def register(subparsers) -> None:
    """Add ``record``, ``play`` and ``bag`` to the ``ff`` command's subparsers."""
    record = subparsers.add_parser("record", help="record topics to a rosbag2 MCAP bag")
    record.add_argument("topics", nargs="*", metavar="TOPIC", help="topics to record")
    record.add_argument(
        "-o", "--output", type=Path, help="bag directory (default rosbag2_YYYY_MM_DD-HH_MM_SS)"
    )
    record.add_argument("-a", "--all", action="store_true", help="record every (non-hidden) topic")
    record.add_argument("-e", "--regex", help="also record topics fully matching this regular expression")
    record.add_argument("-x", "--exclude", help="do not record topics fully matching this regular expression")
    record.add_argument("--storage-preset-profile", choices=sorted(STORAGE_PRESETS), default="none")
    record.add_argument(
        "--compression", choices=COMPRESSIONS, help="MCAP chunk compression (overrides the preset)"
    )
    record.add_argument(
        "--compression-level", choices=list(COMPRESSION_LEVELS["zstd"]), help="overrides the preset"
    )
    record.add_argument("--chunk-size", type=int, help="MCAP chunk size in bytes (overrides the preset)")
    record.add_argument(
        "-b",
        "--max-bag-size",
        default="0",
        metavar="BYTES",
        help="split the bag into a new file once the current one holds BYTES (at least 1024);"
        " 0 (default): no splitting",
    )
    record.add_argument(
        "-d",
        "--max-bag-duration",
        default="0",
        metavar="S",
        help="split the bag into a new file once a message comes more than S seconds after the current"
        " file's first; 0 (default): no splitting; with both, whichever comes first",
    )
    record.add_argument(
        "--flush-period",
        type=float,
        default=DEFAULT_FLUSH_PERIOD,
        help="seconds between chunk flushes: what a killed recorder can lose (default %(default)s)",
    )
    record.add_argument(
        "--executor",
        choices=("single", "events"),
        default="single",
        help="rclpy executor: single (default; records publish times) or events (no publish times)",
    )
    record.set_defaults(func=_record)

    play = subparsers.add_parser("play", help="play a bag back")
    play.add_argument("bag", type=Path, help="bag directory or .mcap file")
    play.add_argument("-r", "--rate", type=float, default=1.0, help="playback rate factor (default 1)")
    play.add_argument(
        "--clock",
        type=float,
        nargs="?",
        const=DEFAULT_CLOCK_RATE,
        metavar="HZ",
        help=f"publish the bag time on /clock at HZ (default {DEFAULT_CLOCK_RATE:g})",
    )
    play.add_argument("-l", "--loop", action="store_true", help="play again and again until stopped")
    play.add_argument("--topics", nargs="+", metavar="TOPIC", help="play only these topics")
    play.add_argument(
        "--start-offset", type=float, default=0.0, metavar="S", help="skip the bag's first S seconds"
    )
    play.add_argument(
        "--duration", "--playback-duration", type=float, metavar="D", help="play D seconds of the bag"
    )
    play.add_argument("--remap", nargs="+", default=[], metavar="FROM:=TO", help="publish topic FROM as TO")
    play.add_argument(
        "--wait-for-subscribers", action="store_true", help="start only once every topic has a subscriber"
    )
    play.set_defaults(func=_play)

    bag = subparsers.add_parser("bag", help="inspect or repair bags")
    verbs = bag.add_subparsers(dest="verb", metavar="VERB", required=True)
    info = verbs.add_parser(
        "info",
        help="print a bag's duration, times, topics, counts and QoS, and check every chunk's CRC (exit 2 if one fails)",
    )
    info.add_argument("bag", type=Path, help="bag directory or .mcap file")
    info.set_defaults(func=_info)
    recover = verbs.add_parser(
        "recover", help="rebuild a complete bag from a killed recording's .mcap file or (split) bag directory"
    )
    recover.add_argument("file", type=Path, metavar="SOURCE", help="the .mcap file or the bag directory")
    recover.add_argument("-o", "--output", type=Path, required=True, help="new bag directory")
    recover.set_defaults(func=_recover)


def _record(args) -> int:
    from ff_bag import recorder
    from ff_bag.ros_interop import stop_on_signals
    from ff_bag.topics import TopicSelection
    from ff_bag.writer import BagWriter, storage_options

    try:
        selection = TopicSelection(tuple(args.topics), args.regex, args.all, args.exclude)
        overrides = {
            "compression": args.compression,
            "compression_level": args.compression_level,
            "chunk_size": args.chunk_size,
        }
        options = storage_options(
            args.storage_preset_profile,
            flush_period=args.flush_period,
            max_bag_size=_whole_number("max bag size", args.max_bag_size),
            max_bag_duration=_seconds("max bag duration", args.max_bag_duration),
            **{key: value for key, value in overrides.items() if value is not None},
        )
        output = args.output or Path(time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S"))
        stop = stop_on_signals()
        writer = BagWriter(output, options)
    except ValueError as error:
        return _fail("record", error)
    recorder.run(writer, selection, stop, executor=args.executor)
    return 0


def _play(args) -> int:
    from ff_bag import player
    from ff_bag.reader import BagReader
    from ff_bag.ros_interop import stop_on_signals
    from ff_bag.topics import absolute_topic_name, parse_remaps

    try:
        options = player.PlayOptions(
            rate=args.rate,
            start_offset=args.start_offset,
            duration=args.duration,
            loop=args.loop,
            topics=tuple(absolute_topic_name(t) for t in args.topics) if args.topics else None,
            remaps=parse_remaps(args.remap),
            clock_rate=args.clock,
            wait_for_subscribers=args.wait_for_subscribers,
        )
        reader = BagReader(args.bag)
    except ValueError as error:
        return _fail("play", error)
    with reader:
        integrity = reader.verify()  # before anything is published: a corrupted bag is refused whole
        if not integrity.ok:
            return _fail(
                "play", f"{args.bag}: {integrity}; nothing played (`ff bag recover` keeps the intact chunks)"
            )
        try:
            player.run(reader, options, stop_on_signals())
        except ValueError as error:  # e.g. a recorded type that is not installed here
            return _fail("play", error)
    return 0


def _info(args) -> int:
    from ff_bag.info import format_info
    from ff_bag.reader import BagReader

    try:
        with BagReader(args.bag) as reader:
            integrity = reader.verify()
            print(format_info(reader, integrity))
    except ValueError as error:
        return _fail("bag info", error)
    if not integrity.ok:
        return _fail("bag info", f"{args.bag}: {integrity}")
    return 0


def _recover(args) -> int:
    from ff_bag.recover import recover

    try:
        report = recover(args.file, args.output)
    except ValueError as error:
        return _fail("bag recover", error)
    for file in report.files:
        state = "was complete" if file.complete else f"was cut short; read up to the {file.stopped_at}"
        print(f"ff bag recover: {file.name} {state} ({file.messages} messages)")
    for skipped in report.skipped:
        print(f"ff bag recover: skipped an unreadable {skipped}")
    print(f"ff bag recover: wrote {report.metadata.message_count} messages to {args.output}")
    return 0


def _whole_number(what: str, text: str) -> int:
    """A command-line count: the ValueError names ``what`` (argparse's own would print the usage too)."""
    try:
        return int(text)
    except ValueError:
        raise ValueError(f"{what} must be a whole number of bytes, got {text!r}") from None


def _seconds(what: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{what} must be a number of seconds, got {text!r}") from None


def _fail(command: str, error: Exception) -> int:
    print(f"ff {command}: error: {error}", file=sys.stderr)
    return 2
