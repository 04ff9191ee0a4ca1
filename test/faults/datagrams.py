"""Numbered UDP datagrams across the link, to measure it independently of the delay holder and of DDS.

    python -m faults.datagrams send ADDRESS PORT RATE   # on one host: datagrams at RATE Hz
    python -m faults.datagrams receive PORT             # on the other

Each datagram carries its number and the time it was sent (ns, the machine's clock, which both hosts
share). The sender prints ``ready``; on SIGINT/SIGTERM it stops, sends an end datagram carrying how many
it sent (:data:`END_COPIES` times: the link may lose some) and prints ``sent N``. The receiver prints
``ready``, ``ended N`` on the first end datagram, and on SIGINT/SIGTERM one line ``datagrams {json}``:
sent (from the end datagram), received, lost, duplicates, reordered (arrived after a higher number) and
the one-way delay of each datagram received (s, in the order received; the harness summarises them).
Standard library only: it starts at once.
"""

import argparse
import json
import signal
import socket
import struct
import sys
import time

FORMAT = "!qQ"  # number (-1: the end datagram, then its second field is the count sent), sent ns
END_COPIES = 5


def stopper() -> list:
    stopping = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stopping.append(True))
    return stopping


def send(address: str, port: int, rate: float) -> int:
    stopping = stopper()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    print("ready", flush=True)
    count, next_time = 0, time.monotonic()
    while not stopping:
        sock.sendto(struct.pack(FORMAT, count, time.time_ns()), (address, port))
        count += 1
        next_time += 1.0 / rate
        time.sleep(max(0.0, next_time - time.monotonic()))  # the sending rate, not a synchronisation
    for _ in range(END_COPIES):
        sock.sendto(struct.pack(FORMAT, -1, count), (address, port))
    print(f"sent {count}", flush=True)
    return 0


def receive(port: int) -> int:
    stopping = stopper()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    sock.bind(("0.0.0.0", port))
    sock.settimeout(0.2)
    print("ready", flush=True)
    numbers: set[int] = set()
    delays, highest, duplicates, reordered, sent = [], -1, 0, 0, None
    while not stopping:
        try:
            data = sock.recv(64)
        except (TimeoutError, InterruptedError):
            continue
        now = time.time_ns()
        number, value = struct.unpack(FORMAT, data)
        if number < 0:
            if sent is None:
                print(f"ended {value}", flush=True)
            sent = value
            continue
        if number in numbers:
            duplicates += 1
            continue
        numbers.add(number)
        reordered += number < highest
        highest = max(highest, number)
        delays.append((now - value) * 1e-9)
    result = {
        "sent": sent,
        "received": len(numbers),
        "lost": None if sent is None else sent - len(numbers),
        "duplicates": duplicates,
        "reordered": reordered,
        "delays": [round(d, 6) for d in delays],
    }
    print("datagrams " + json.dumps(result), flush=True)
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    verbs = parser.add_subparsers(dest="verb", required=True)
    sender = verbs.add_parser("send")
    sender.add_argument("address")
    sender.add_argument("port", type=int)
    sender.add_argument("rate", type=float, help="Hz")
    receiver = verbs.add_parser("receive")
    receiver.add_argument("port", type=int)
    args = parser.parse_args()
    return send(args.address, args.port, args.rate) if args.verb == "send" else receive(args.port)


if __name__ == "__main__":
    sys.exit(main())
