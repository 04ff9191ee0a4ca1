"""Delay on a link without netem: an NFQUEUE reader that holds each queued packet, then accepts it.

This kernel has no ``netem`` qdisc. nftables can hand packets to userspace (``queue num N``), and the
kernel keeps each one until userspace gives a verdict on it; giving ``NF_ACCEPT`` some seconds after the
packet arrived delays that direction of the link by that much. The protocol (nfnetlink_queue) is spoken
here over a raw netlink socket: bind the queue, ask for metadata only, read packet ids, send verdicts.
Run it inside the namespace whose table queues the packets (one holder per direction: the robot host's
holds the uplink, the operator host's the downlink):

    python -m faults.nfqueue --queue 0 --delay 3.5 [--jitter 0.1] [--loss 0.01] [--seed 1]

``--delay``, ``--jitter`` and ``--loss`` mean what they mean for ``ff link``
(:class:`ff_teleop.link.LinkDirection`: s; a fraction of the delay; a probability), but the link stays a
FIFO: each packet is lost (``NF_DROP`` at once, independently, with probability ``loss``) or held for
:meth:`FifoJitter.delay` at its arrival, a delay that varies slowly enough (:func:`knot_period`) that a
packet never overtakes the one before it. A real link's delay drifts (path length, queues) rather than
shuffling packets, and DDS needs the order: a best-effort reader drops a sample older than the last it
took, so a reordering link would lose samples that no loss was set for. Being FIFO, the held packets are
released by one batch verdict (every id up to the newest due), a syscall per release rather than per
packet.

It prints ``ready`` once bound and, on SIGINT/SIGTERM, accepts whatever it holds and prints one line
``holder {json}``: the packets queued, accepted, dropped, never seen (gaps in the kernel's packet ids: a
queue or socket overflow) and released out of order (0 by construction; counted, not assumed), the holds
measured (verdict time minus the time it read the packet: :func:`ff_teleop.link.delay_summary`), its
CPU time (since ``ready``) and how long it ran.
"""

import argparse
import collections
import errno
import json
import os
import random
import resource
import select
import signal
import socket
import struct
import sys
import time

from ff_teleop.link import LinkDirection, delay_summary

NETLINK_NETFILTER = 12
NFNL_SUBSYS_QUEUE = 3
NFQNL_MSG_PACKET, NFQNL_MSG_VERDICT, NFQNL_MSG_CONFIG, NFQNL_MSG_VERDICT_BATCH = 0, 1, 2, 3
NFQA_CFG_CMD, NFQA_CFG_PARAMS, NFQA_CFG_QUEUE_MAXLEN = 1, 2, 3
NFQNL_CFG_CMD_BIND = 1
NFQNL_COPY_META = 1
NFQA_PACKET_HDR, NFQA_VERDICT_HDR = 1, 2
NF_DROP, NF_ACCEPT = 0, 1
NLM_F_REQUEST, NLM_F_ACK = 1, 4
NLMSG_ERROR = 2
QUEUE_LENGTH = 65536  # packets the kernel holds for us: 16 s of 4000 packets/s
MIN_KNOT_PERIOD = 1.0  # s, the shortest time over which the delay drifts from one draw to the next


def attribute(kind: int, payload: bytes) -> bytes:
    length = 4 + len(payload)
    return struct.pack("=HH", length, kind) + payload + b"\0" * (-length % 4)


def message(kind: int, queue: int, attributes: bytes, flags: int = NLM_F_REQUEST, sequence: int = 0) -> bytes:
    body = struct.pack("=BBH", socket.AF_UNSPEC, 0, socket.htons(queue)) + attributes
    return struct.pack("=IHHII", 16 + len(body), (NFNL_SUBSYS_QUEUE << 8) | kind, flags, sequence, 0) + body


def attributes_of(payload: bytes) -> dict[int, bytes]:
    found, offset = {}, 0
    while offset + 4 <= len(payload):
        length, kind = struct.unpack_from("=HH", payload, offset)
        if length < 4:
            break
        found[kind & 0x7FFF] = payload[offset + 4 : offset + length]
        offset += (length + 3) & ~3
    return found


def knot_period(delay: float, jitter: float) -> float:
    """s between the delay's independent draws, so that the link stays FIFO: the delay is interpolated
    linearly between draws ``delay * (1 + jitter * u)``, u uniform on [-1, 1], so it changes by at most
    ``2 * delay * jitter`` over a period T; a packet's release (its arrival plus its delay) then grows with
    its arrival at a rate of at least ``1 - 2 * delay * jitter / T``, here at least 1/2 (T at least
    ``4 * delay * jitter``, and :data:`MIN_KNOT_PERIOD`): a later packet is released later.

    >>> round(knot_period(3.5, 0.1), 9), knot_period(0.3, 0.1)
    (1.4, 1.0)
    """
    return max(MIN_KNOT_PERIOD, 4.0 * delay * jitter)


class FifoJitter:
    """The delay at each instant: ``delay * (1 + jitter * u(t))``, u linear between uniform draws on
    [-1, 1] every :func:`knot_period` (seeded): within ``delay * [1 - jitter, 1 + jitter]``, and a FIFO."""

    def __init__(self, direction: LinkDirection, seed: int | None, start: float):
        self.direction = direction
        self.period = knot_period(direction.delay, direction.jitter)
        self.random = random.Random(seed)
        self.start = start
        self.knots = [self.random.uniform(-1.0, 1.0), self.random.uniform(-1.0, 1.0)]

    def delay(self, now: float) -> float:
        position = max(0.0, now - self.start) / self.period
        index = int(position)
        while len(self.knots) < index + 2:
            self.knots.append(self.random.uniform(-1.0, 1.0))
        fraction = position - index
        u = (1.0 - fraction) * self.knots[index] + fraction * self.knots[index + 1]
        return self.direction.delay * (1.0 + self.direction.jitter * u)


class Holder:
    def __init__(self, queue: int):
        self.queue = queue
        self.overflows = 0  # the socket's buffer overflowed (ENOBUFS): packets were queued unseen
        self.sock = socket.socket(socket.AF_NETLINK, socket.SOCK_RAW, NETLINK_NETFILTER)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
        self.sock.bind((0, 0))
        self.configure(attribute(NFQA_CFG_CMD, struct.pack("=BxH", NFQNL_CFG_CMD_BIND, 0)))
        self.configure(attribute(NFQA_CFG_PARAMS, struct.pack(">IB", 0, NFQNL_COPY_META) + b"\0" * 3))
        self.configure(attribute(NFQA_CFG_QUEUE_MAXLEN, struct.pack(">I", QUEUE_LENGTH)))

    def configure(self, attributes: bytes) -> None:
        self.sock.send(message(NFQNL_MSG_CONFIG, self.queue, attributes, NLM_F_REQUEST | NLM_F_ACK, 1))
        reply = self.sock.recv(65536)
        _, kind = struct.unpack_from("=IH", reply)
        if kind == NLMSG_ERROR:
            (error,) = struct.unpack_from("=i", reply, 16)
            if error:
                raise OSError(-error, f"nfqueue config: {os.strerror(-error)}")

    def packets(self) -> list[int]:
        """Ids of the packets queued since the last call (non-blocking)."""
        ids = []
        while True:
            try:
                data = self.sock.recv(1 << 16, socket.MSG_DONTWAIT)
            except BlockingIOError:
                return ids
            except OSError as error:
                if error.errno != errno.ENOBUFS:
                    raise
                self.overflows += 1
                continue
            offset = 0
            while offset + 16 <= len(data):
                length, kind = struct.unpack_from("=IH", data, offset)
                if kind == (NFNL_SUBSYS_QUEUE << 8) | NFQNL_MSG_PACKET:
                    header = attributes_of(data[offset + 20 : offset + length]).get(NFQA_PACKET_HDR)
                    if header:
                        ids.append(struct.unpack_from(">I", header)[0])
                offset += (length + 3) & ~3

    def verdict(self, packet_id: int, verdict: int = NF_ACCEPT, batch: bool = False) -> None:
        """``verdict`` on one packet, or (``batch``) on every queued packet up to ``packet_id``."""
        header = attribute(NFQA_VERDICT_HDR, struct.pack(">II", verdict, packet_id))
        self.sock.send(message(NFQNL_MSG_VERDICT_BATCH if batch else NFQNL_MSG_VERDICT, self.queue, header))


class Tally:
    """What the holder did, counted: ids seen in order, gaps, drops, holds."""

    def __init__(self):
        self.last_id = 0  # the kernel numbers a queue's packets 1, 2, ...
        self.queued = self.unseen = self.dropped = self.reordered = 0
        self.holds: list[float] = []

    def seen(self, packet_id: int) -> None:
        self.queued += 1
        self.unseen += max(0, packet_id - self.last_id - 1)
        self.last_id = max(self.last_id, packet_id)

    def summary(self, direction: LinkDirection, started: tuple[float, float], overflows: int) -> dict:
        """``started``: (monotonic s, CPU s) when it was ready: its imports are no part of the holding."""
        elapsed = time.monotonic() - started[0]
        cpu = cpu_time() - started[1]
        return {
            "delay_s": direction.delay,
            "jitter": direction.jitter,
            "loss": direction.loss,
            "queued": self.queued,
            "accepted": len(self.holds),
            "dropped": self.dropped,
            "unseen": self.unseen,
            "overflows": overflows,
            "reordered": self.reordered,
            "holds": delay_summary(self.holds),
            "elapsed_s": round(elapsed, 3),
            "cpu_s": round(cpu, 3),
            "cpu_fraction": round(cpu / elapsed, 4) if elapsed > 0 else 0.0,
            "packets_per_s": round(self.queued / elapsed, 1) if elapsed > 0 else 0.0,
        }


def cpu_time() -> float:
    """s of CPU this process used so far (user and system)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--queue", type=int, default=0)
    parser.add_argument("--delay", type=float, required=True, help="s each packet is held (its median)")
    parser.add_argument("--jitter", type=float, default=0.0, help="the delay's spread, a fraction of it")
    parser.add_argument("--loss", type=float, default=0.0, help="probability that a packet is dropped")
    parser.add_argument("--seed", type=int, help="of the loss and jitter draws")
    args = parser.parse_args()
    try:
        direction = LinkDirection(args.delay, args.jitter, args.loss)
    except ValueError as error:
        parser.error(str(error))
    stopping = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stopping.append(True))
    holder = Holder(args.queue)
    started = (time.monotonic(), cpu_time())
    jitter = FifoJitter(direction, args.seed, started[0])
    losses = random.Random(None if args.seed is None else args.seed + 1)
    print("ready", flush=True)
    held: collections.deque[tuple[float, float, int]] = collections.deque()  # (due, arrival, id)
    tally = Tally()
    while not stopping:
        timeout = max(0.0, held[0][0] - time.monotonic()) if held else 0.5
        try:
            select.select([holder.sock], [], [], timeout)
        except InterruptedError:
            continue
        now = time.monotonic()
        for packet_id in holder.packets():
            tally.seen(packet_id)
            if losses.random() < direction.loss:
                holder.verdict(packet_id, NF_DROP)
                tally.dropped += 1
                continue
            due = now + jitter.delay(now)
            tally.reordered += bool(held) and due < held[-1][0]
            held.append((due, now, packet_id))
        now = time.monotonic()
        newest = None
        while held and held[0][0] <= now:
            _, arrival, newest = held.popleft()
            tally.holds.append(now - arrival)
        if newest is not None:
            holder.verdict(newest, NF_ACCEPT, batch=True)
    if held:
        holder.verdict(held[-1][2], NF_ACCEPT, batch=True)
    print("holder " + json.dumps(tally.summary(direction, started, holder.overflows)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
