"""The faults of issue 13, each run on a :class:`~faults.suite.TwoHostSuite` and measured.

A scenario drives the operator probe (the scripted operator station), injects its fault, waits on
what the robot probe observes, and returns :class:`~faults.measure.Finding` rows. Fault durations
(a partition's length, a freeze's) are the fault itself; every wait for an effect is a condition with
a deadline.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import subprocess
import sys
import time

import numpy as np

from faults import measure as m
from faults.suite import CONTROL_NICENESS, Q_START, RECORD_SPLIT, HostProcess, TwoHostSuite, python_module
from ff_teleop.link import LinkDirection, delay_summary

TWIST = (0.01, 0.0, 0.005, 0.0, 0.0, 0.0)  # m/s, rad/s, world axes: a slow jog
OPERATOR_RATE = 50.0  # Hz, as operator_station
# The reader on the robot probe whose QoS is ff_teleop's ~/twist_cmds subscription.
TELEOP_READER = "twist_be"


def twist_line(offset: float = 0.0, values=TWIST) -> str:
    return f"twist {OPERATOR_RATE:g} {offset:g} " + " ".join(f"{v:g}" for v in values)


def _moving_now(s: TwoHostSuite, after: int) -> bool:
    rows = s["probe_robot"].observations["cmd"][after:]
    return len(rows) >= 5 and all(any(float(v) != 0.0 for v in r[3:]) for r in rows[-5:])


def start_commanding(s: TwoHostSuite, line: str | None = None) -> int:
    """The operator commands; returns once ff_teleop's joint commands move the arm (ns of the mark)."""
    robot = s["probe_robot"]
    after = len(robot.observations["cmd"])
    s["probe_operator"].send(line or twist_line())
    t = s.mark("commanding")
    robot.wait(lambda: _moving_now(s, after), 30.0, "joint commands moving the arm")
    return t


def stop_commanding(s: TwoHostSuite) -> int:
    s["probe_operator"].send("stop")
    return s.mark("operator stops")


def wait_at_rest(s: TwoHostSuite, timeout: float = 10.0) -> None:
    robot = s["probe_robot"]
    after = len(robot.observations["cmd"])

    def resting():
        rows = robot.observations["cmd"][after:]
        return len(rows) >= 10 and not any(float(v) != 0.0 for r in rows[-10:] for v in r[3:])

    robot.wait(resting, timeout, "the arm at rest")


def wait_cycles(s: TwoHostSuite, count: int) -> None:
    """Observe ``count`` more joint commands (ff_teleop's cycles: 10 ms each)."""
    s["probe_robot"].wait_for_observation("cmd", count, timeout=count * m.CYCLE * 5 + 10.0)


def reset_sim(s: TwoHostSuite, target=None) -> None:
    """ff_sim's arm back to Q_START, its base at the origin (and its target at ``target``: pose
    ``x y z qx qy qz qw`` and angular velocity, rad/s, world axes, if given)."""
    robot = s["probe_robot"]
    mark = len(robot.lines)
    robot.send(
        " ".join(
            ["reset", *map(str, Q_START), *(["target", *(f"{v:.9g}" for v in target)] if target else [])]
        )
    )
    robot.wait_for_line(r"^response reset .* True", timeout=20.0, after=mark)


# --------------------------------------------------------------------------------- partitions
def partition_while_commanding(
    s: TwoHostSuite, seconds: float, expected_delay: float = 0.0, over: str = ""
) -> list[m.Finding]:
    """The operator commands throughout; the link is cut for ``seconds``, then healed. ``expected_delay``:
    ff_teleop's ``expected_link_delay`` (the link ``over`` which it runs, if not the plain one)."""
    robot = s["probe_robot"]
    start_commanding(s)
    wait_cycles(s, 100)
    t_cut = s.partition()
    time.sleep(seconds)
    t_heal = s.heal()
    robot.wait(
        lambda: m.first_cycle_on(robot.observations["status"][-50:], t_heal) and _moving_after(robot, t_heal),
        30.0,
        "fresh twists moving the arm after healing",
    )
    wait_cycles(s, 50)
    stop_commanding(s)
    wait_at_rest(s)
    return [analyse_partition(robot.observations, t_cut, t_heal, seconds, expected_delay, over)]


def _moving_after(robot, t_ns: int) -> bool:
    return any(
        int(r[2]) > t_ns and any(float(v) != 0 for v in r[3:]) for r in robot.observations["cmd"][-50:]
    )


def analyse_partition(
    obs, t_cut: int, t_heal: int, seconds: float, expected_delay: float = 0.0, over: str = ""
) -> m.Finding:
    """The stop bound counts from when the last twist took effect: its arrival, or over a link with an
    ``expected_delay`` its stamp plus that delay (:func:`ff_teleop.command_age.due_at`)."""
    held, arrival = last_arrival(obs, t_cut, t_heal)
    last = max(arrival, held + int(expected_delay * 1e9))
    times, values = m.commands(m.window(obs["cmd"], last, None))
    go = m.moving(values)
    first_fresh = m.first_cycle_on(obs["status"], held + 1)  # ff_teleop's first cycle on a newer twist
    zero_index = np.flatnonzero(~go)
    zero = int(times[zero_index[0]]) if len(zero_index) else None
    stopped = zero is not None and zero < first_fresh
    stop_latency = (zero - last) * m.NS if stopped else math.inf
    moved_again = int(times[np.flatnonzero(go & (times > t_heal))[0]])
    # Between the bound after the last arrival and the first fresh twist, every command must be zero.
    # A moving command is that cycle's own if a status on a newer twist comes within two cycles of it:
    # ff_teleop publishes each command's status right after it, but the probe's two readers may take the
    # pair in either order.
    newer = np.array(sorted(int(r[2]) for r in obs["status"] if int(r[5]) > held), dtype=np.int64)
    window = 2 * m.CYCLE * 1e9
    owned = np.searchsorted(newer, times + window, side="right") > np.searchsorted(newer, times - window)
    late = go & (times >= last + m.STOP_BOUND * 1e9) & (times < first_fresh + window) & ~owned
    stale = [st for st in m.statuses(m.window(obs["status"], last, first_fresh)) if st[1] == m.COMMAND_STALE]
    reason = stale[0][2] if stale else "(none)"
    first_fresh_by = {
        key: min((int(r[1]) for r in obs[key] if int(r[3]) >= t_heal), default=None)
        for key in ("twist_rel", "twist_be")
    }
    values_ = {
        "stop_latency": stop_latency,
        "stopped": stopped,
        "late_moving": int(late.sum()),
        "late_after": [round((int(t) - last) * m.NS, 3) for t in times[late]],  # s after the bound's start
        "resume_latency": (moved_again - t_heal) * m.NS,
        "fresh_after_heal": {k: (v - t_heal) * m.NS if v else math.inf for k, v in first_fresh_by.items()},
        "stale_reason": reason,
        "stale_detected": ((stale[0][0] - last) * m.NS) if stale else math.inf,
        "series": _series(obs, t_cut - int(1.5e9), moved_again + int(1e9)),
        "events": {
            "cut": t_cut,
            "heal": t_heal,
            "last arrival": arrival,
            "in effect": last,
            "held stamp": held,
            "first fresh cycle": first_fresh,
        },
    }
    since = (
        "arrived" if not expected_delay else f"took effect (stamp + expected_link_delay {expected_delay:g} s)"
    )
    if stopped:
        measured = f"zero {m.fmt_ms(stop_latency)} after the last twist {since}"
    else:
        ramp = (
            float(np.abs(values[times < first_fresh]).max(axis=1).min())
            if (times < first_fresh).any()
            else 0.0
        )
        measured = f"ramping ({ramp:.4f} rad/s left) when fresh twists came back"
    measured += (
        f"; partition {(t_heal - t_cut) * m.NS:.2f} s long; status {reason.split(' for ')[0]!r} after {m.fmt_ms(values_['stale_detected'])}; moving again "
        f"{m.fmt_ms(values_['resume_latency'])} after healing"
    )
    holds = (
        stop_latency <= m.STOP_BOUND or (not stopped and seconds < m.STOP_BOUND + 0.05)
    ) and not late.any()
    holds = holds and bool(stale) and ("no command" in reason or "stamped" in reason)
    return m.Finding(
        f"partition {seconds:g} s while commanding" + (f" over {over}" if over else ""),
        f"joint commands zero within {m.fmt_ms(m.STOP_BOUND)} of the last "
        + ("arrival" if not expected_delay else "twist's taking effect")
        + " (incoming_command_timeout + stop_time + one cycle); status COMMAND_STALE",
        measured,
        holds=holds,
        values=values_,
    )


def last_arrival(obs, t_cut: int, t_heal: int) -> tuple[int, int]:
    """(stamp, arrival) of ff_teleop's last command before the partition: the stamp its status carries
    while stale, its arrival the earliest among the robot probe's readers that received it (each reader
    gets its own packet)."""
    stamp = max(int(r[5]) for r in m.window(obs["status"], t_cut + int(0.15e9), t_heal))
    seen = [int(r[1]) for key in ("twist_rel", "twist_be") for r in obs[key] if int(r[3]) == stamp]
    if seen:
        return stamp, min(seen)
    # The cut fell between ff_teleop's copy and the probe's: the stamp plus the link's median latency.
    before = [(int(r[1]) - int(r[3])) for r in obs["twist_be"] if int(r[3]) < stamp][-200:]
    return stamp, stamp + int(np.median(before))


def _series(obs, start: int, end: int) -> dict:
    """What a figure of the fault shows: joint commands and twist arrivals around it."""
    times, values = m.commands(m.window(obs["cmd"], start, end))
    series = {"cmd_t": times, "cmd_max": np.abs(values).max(axis=1) if len(values) else values}
    for key in ("twist_rel", "twist_be"):
        received, stamps = m.twists(m.window(obs[key], start, end, column=1))
        series[key] = (received, stamps)
    return series


def stale_after_healing(s: TwoHostSuite, seconds: float = 3.0, how: str = "stop", stamped: bool = True):
    """The operator's station stops publishing (alive: its writer resends on healing) or is killed during
    a partition, its last twists non-zero; nothing it sent may move the arm after the link heals."""
    robot = s["probe_robot"]
    values = " ".join(f"{v:g}" for v in TWIST)
    line = (
        f"twist_reliable {OPERATOR_RATE:g} 0 {values}" if stamped else f"unstamped {OPERATOR_RATE:g} {values}"
    )
    start_commanding(s, line)
    wait_cycles(s, 50)
    t_cut = s.partition()
    time.sleep(0.5)
    t_gone = s.kill("probe_operator") if how == "kill" else stop_commanding(s)
    time.sleep(seconds - 0.5)
    t_heal = s.heal()
    if how == "stop" and stamped:
        # The reliable writer resends within a heartbeat period (measured 1.8-1.9 s): wait for them to arrive.
        robot.wait(
            lambda: any(int(r[1]) > t_heal for r in robot.observations["twist_rel"]),
            10.0,
            "the resent twists",
        )
    wait_cycles(
        s, 300
    )  # 3 s after healing (or after the resends): anything that was going to move the arm did
    obs = robot.observations
    times, values = m.commands(m.window(obs["cmd"], t_heal, None))
    go = m.moving(values)
    resent = {
        key: [(int(r[1]) - int(r[3])) * m.NS for r in obs[key] if int(r[1]) > t_heal]
        for key in ("twist_rel", "twist_be")
    }
    after = [st for st in m.statuses(m.window(obs["status"], t_heal, None)) if st[1] == m.COMMAND_STALE]
    reasons = m.reason_kinds(st[2] for st in after)
    moved_for = (times[go][-1] - times[go][0]) * m.NS + m.CYCLE if go.any() else 0.0
    if how == "kill":
        s.start("probe_operator")
        s["probe_operator"].wait_for_line(r"twist_subscribers [1-9]", timeout=60.0)
    kind = "stamped" if stamped else "unstamped"
    delivered = ", ".join(
        f"{len(v)} by a {'reliable' if k == 'twist_rel' else 'best-effort'} reader"
        + (f" ({min(v):.2f}-{max(v):.2f} s old)" if v else "")
        for k, v in resent.items()
    )
    return [
        m.Finding(
            f"partition {seconds:g} s, operator station {'stops publishing (alive)' if how == 'stop' else 'killed'} "
            f"during it, {kind} twists",
            "no joint command from a twist sent before or during the partition: 0 non-zero after healing",
            f"{int(go.sum())} non-zero joint commands after healing (moving {m.fmt_ms(moved_for)}); "
            f"twists delivered after healing: {delivered}",
            holds=not go.any(),
            values={
                "nonzero_after_heal": int(go.sum()),
                "resent": resent,
                "reasons": reasons,
                "events": {"cut": t_cut, "gone": t_gone, "heal": t_heal},
                "series": _series(obs, t_cut - int(1e9), t_heal + int(3e9)),
            },
        )
    ]


# ---------------------------------------------------------------------------------------- loss
def commanded_run(
    s: TwoHostSuite, seconds: float, percent: float = 0.0, reliable_writer: bool = False
) -> dict:
    """From a reset arm, command TWIST for ``seconds`` with ``percent`` loss on the link; the observations.
    ``reliable_writer``: the twists come from a reliable writer (depth 10), read by both probe readers."""
    reset_sim(s)
    wait_at_rest(s)
    robot, operator, view = s["probe_robot"], s["probe_operator"], s["probe_view"]
    starts = {key: len(robot.observations[key]) for key in robot.observations} | {
        key: len(view.observations[key]) for key in ("js_rel", "js_be")
    }
    if percent:
        s.loss(percent)
    line = twist_line()
    operator.send(line.replace("twist ", "twist_reliable ", 1) if reliable_writer else line)
    t0 = s.mark(f"commanding, loss {percent:g} %")
    robot.wait_for_observation("cmd", int(seconds / m.CYCLE), timeout=seconds * 5 + 10)
    t1 = stop_commanding(s)
    dropped = s.hosts.dropped() if percent else 0
    s.heal()
    wait_at_rest(s)
    obs = {key: rows[starts.get(key, 0) :] for key, rows in robot.observations.items()}
    obs |= {key: view.observations[key][starts[key] :] for key in ("js_rel", "js_be")}
    return {
        "obs": obs,
        "t0": t0,
        "t1": t1,
        "percent": percent,
        "dropped": dropped,
        "reliable": reliable_writer,
    }


def clean_baseline(s: TwoHostSuite, seconds: float, attempts: int = 3) -> dict:
    """The no-loss run the lossy ones are compared with: one in which ff_teleop never halted (a halt with
    no fault is this shared machine starving a process; such a run is no reference). The last try if none."""
    for _ in range(attempts):
        run = commanded_run(s, seconds)
        codes = [
            st[1] for st in m.statuses(m.window(run["obs"]["status"], run["t0"] + int(0.3e9), run["t1"]))
        ]
        if m.COMMAND_STALE not in codes:
            break
    return run


def ee_path(obs, t0: int, robot_model) -> tuple[np.ndarray, np.ndarray]:
    """(s since t0, ee position relative to its start) from the robot probe's joint states and base poses."""
    bases = {int(r[3]): np.array([float(v) for v in r[4:11]]) for r in obs["base"]}
    rows = []
    for r in obs["js"]:
        stamp = int(r[3])
        if stamp in bases and stamp >= t0:
            q = np.array([float(v) for v in r[4:11]])
            rows.append(((stamp - t0) * m.NS, robot_model.ee_pose(q, bases[stamp])[:3]))
    times = np.array([t for t, _ in rows])
    positions = np.array([p for _, p in rows])
    return times, positions - positions[0]


def analyse_loss(run: dict, baseline: dict, robot_model) -> m.Finding:
    obs, t0, t1 = run["obs"], run["t0"], run["t1"]
    settle = t0 + int(0.3e9)  # the first twist's way to the arm
    codes = [st[1] for st in m.statuses(m.window(obs["status"], settle, t1))]
    stale = m.fraction([c == m.COMMAND_STALE for c in codes])
    times, values = m.commands(m.window(obs["cmd"], t0, t1 + int(0.5e9)))
    accel = m.largest_acceleration(times, values)
    finite = bool(np.isfinite(values).all())
    peak = float(np.abs(values).max())
    tb, pb = ee_path(baseline["obs"], baseline["t0"], robot_model)
    tl, pl = ee_path(obs, t0, robot_model)
    horizon = min(tb[-1], tl[-1], (t1 - t0) * m.NS)
    grid = np.arange(0.0, horizon, 0.01)
    interp = lambda t, p: np.column_stack([np.interp(grid, t, p[:, i]) for i in range(3)])  # noqa: E731
    error = np.linalg.norm(interp(tl, pl) - interp(tb, pb), axis=1)
    gaps = {}
    for key in ("twist_rel", "twist_be"):
        received, stamps = m.twists(m.window(obs[key], settle, t1, column=1))
        _, ages = m.newest_age(received, stamps, settle, t1)
        gaps[key] = {
            "stale_fraction": m.fraction(ages > m.INCOMING_COMMAND_TIMEOUT),
            "max_age": float(ages.max()),
        }
    views = {}
    for key in ("js_rel", "js_be"):
        received = np.array([int(r[1]) for r in obs[key]], dtype=np.int64)
        stamps = np.array([int(r[3]) for r in obs[key]], dtype=np.int64)
        _, ages = m.newest_age(received, stamps, settle, t1)
        views[key] = {"p99": float(np.percentile(ages, 99)), "max_age": float(ages.max()),
                      "stale_fraction": m.fraction(ages > m.STATE_TIMEOUT)}  # fmt: skip
    percent = run["percent"]
    writer = ", reliable station writer" if run.get("reliable") else ""
    following = stale < 0.02 if percent <= 20 else True
    holds = following and finite and peak <= m.RATE_LIMIT * (1 + 1e-9)
    return m.Finding(
        f"loss {percent:g} % of packets (both ways){writer}",
        ("arm follows (< 2 % of cycles halted)" if percent <= 20 else "halts and resumes")
        + "; |rate| <= 5 deg/s; no NaN; largest joint acceleration reported",
        f"{100 * stale:.2f} % of cycles halted for staleness; ee {1e3 * error.max():.1f} mm off the no-loss run "
        f"(at the end {1e3 * error[-1]:.1f} mm); max rate {math.degrees(peak):.2f} deg/s; "
        f"largest joint acceleration {accel:.3f} rad/s²; NaN: {'none' if finite else 'YES'}",
        lost=f"{run['dropped']} packets dropped by the fault",
        holds=holds,
        values={
            "stale_fraction": stale,
            "error": error,
            "error_t": grid,
            "accel": accel,
            "peak": peak,
            "finite": finite,
            "twist_readers": gaps,
            "views": views,
        },
    )


# --------------------------------------------------------------------------------------- delay
DATAGRAM_PORT = 47000
DATAGRAM_RATE = 100.0  # Hz each way: the link measured beside the DDS traffic, a small share of it


class DelayedLink:
    """Context manager: the link delayed, jittered and made lossy per direction by two NFQUEUE holders
    (``faults.nfqueue``: the uplink's on the robot host, the downlink's on the operator host), and
    measured each way by numbered datagrams (``faults.datagrams``). On leaving, :attr:`measured` has per
    direction the holder's summary (its holds, drops, unseen and reordered packets, CPU) and the
    datagrams' (one-way delays, lost, reordered)."""

    def __init__(self, s: TwoHostSuite, uplink: LinkDirection, downlink: LinkDirection, seed: int = 0):
        self.s, self.seed = s, seed
        self.directions = {"uplink": uplink, "downlink": downlink}
        ops, rb = s.hosts.operator, s.hosts.robot
        # direction: (its receiving host, its sending host)
        self.ends = {"uplink": (rb, ops), "downlink": (ops, rb)}
        self.processes: dict[str, HostProcess] = {}
        self.measured: dict[str, dict] = {}

    def _start(self, name: str, host, module: str, *args, niceness: int = 0) -> HostProcess:
        spec = dataclasses.replace(python_module(name, host.name, module, "^ready", *args), niceness=niceness)
        process = HostProcess(spec, host, self.s.env, self.s.workdir)
        self.processes[name] = process
        return process

    def __enter__(self) -> DelayedLink:
        """The holders first (a queue no holder reads drops its packets), then the datagrams' receivers,
        then their senders (a datagram sent to no receiver would count as lost)."""
        try:
            started = []
            for index, (name, d) in enumerate(self.directions.items()):
                # The holder is the network: it runs at the control loop's priority, not to be starved.
                started.append(self._start(f"delay_{name}", self.ends[name][0], "faults.nfqueue", "--delay", str(d.delay),
                                           "--jitter", str(d.jitter), "--loss", str(d.loss),
                                           "--seed", str(self.seed + 2 * index), niceness=CONTROL_NICENESS))  # fmt: skip
            self._ready(started)
            for name in self.directions:
                self.s.hosts.queue_to(self.ends[name][0], 0)
            self._ready([self._start(f"datagrams_in_{name}", self.ends[name][0], "faults.datagrams", "receive",
                                     str(DATAGRAM_PORT)) for name in self.directions])  # fmt: skip
            self._ready([self._start(f"datagrams_out_{name}", self.ends[name][1], "faults.datagrams", "send",
                                     self.ends[name][0].address, str(DATAGRAM_PORT), str(DATAGRAM_RATE))
                         for name in self.directions])  # fmt: skip
        except BaseException:
            self.__exit__(*sys.exc_info())
            raise
        up, down = (describe(d) for d in self.directions.values())
        self.s.mark(f"link delayed: uplink {up}, downlink {down}")
        return self

    @staticmethod
    def _ready(processes: list[HostProcess]) -> None:
        for process in processes:
            process.wait_for_line("^ready", timeout=60.0)

    def __exit__(self, *exc) -> None:
        """Stop the datagrams, wait for the last to cross (the end datagram), stop the holders."""
        for name in self.directions:
            if f"datagrams_out_{name}" in self.processes:
                self.processes[f"datagrams_out_{name}"].stop()
        for name, d in self.directions.items():
            receiver = self.processes.get(f"datagrams_in_{name}")
            if receiver is not None and (not exc or exc[0] is None):
                receiver.wait_for_line("^ended ", timeout=2 * d.delay * (1 + d.jitter) + 30.0)
        for name in self.directions:
            if f"datagrams_in_{name}" in self.processes:
                self.processes[f"datagrams_in_{name}"].stop()
        for name in self.directions:
            holder = self.processes.get(f"delay_{name}")
            if holder is not None:
                with contextlib.suppress(RuntimeError):
                    self.s.hosts.unqueue(self.ends[name][0])
                holder.stop()
        self.s.mark("link delay removed")
        for name in self.directions:
            datagrams = _json_line(self.processes.get(f"datagrams_in_{name}"), "datagrams")
            if datagrams:
                datagrams["delays"] = delay_summary(datagrams["delays"])
            self.measured[name] = {"holder": _json_line(self.processes.get(f"delay_{name}"), "holder"),
                                   "datagrams": datagrams}  # fmt: skip

    @property
    def expected_delay(self) -> float:
        """The uplink's largest delay: ff_teleop's ``expected_link_delay`` for it."""
        uplink = self.directions["uplink"]
        return uplink.delay * (1.0 + uplink.jitter)


def _json_line(process: HostProcess | None, key: str) -> dict:
    line = next((ln for ln in (process.lines if process else []) if ln.startswith(key + " ")), None)
    return json.loads(line.split(" ", 1)[1]) if line else {}


def describe(direction: LinkDirection) -> str:
    return f"{direction.delay:g} s ± {100 * direction.jitter:g} %, loss {100 * direction.loss:g} %"


def distribution(summary: dict) -> str:
    """'median [p5, p95], max' of a :func:`~ff_teleop.link.delay_summary`, in s."""
    if not summary.get("count"):
        return "none measured"
    return (
        f"median {summary['median_s']:.3f} s [p5 {summary['p5_s']:.3f}, p95 {summary['p95_s']:.3f}], "
        f"max {summary['max_s']:.3f} s ({summary['count']})"
    )


def link_report(link: DelayedLink) -> str:
    """The delays the link measured, per direction, as reported next to a result."""
    parts = []
    for name, measured in link.measured.items():
        holder, datagrams = measured.get("holder", {}), measured.get("datagrams", {})
        parts.append(
            f"{name} {describe(link.directions[name])}: datagrams {distribution(datagrams.get('delays', {}))}, "
            f"{datagrams.get('lost')} of {datagrams.get('sent')} lost, {datagrams.get('reordered')} reordered; "
            f"holder {holder.get('queued')} packets ({holder.get('packets_per_s')}/s), {holder.get('dropped')} dropped, "
            f"{holder.get('unseen')} unseen, CPU {100 * holder.get('cpu_fraction', math.nan):.1f} % of a core"
        )
    return "; ".join(parts)


def link_brief(link: DelayedLink) -> str:
    """The one-way delays the datagrams measured, per direction: what a result over the link is next to."""
    return ", ".join(
        f"{name} {distribution(measured.get('datagrams', {}).get('delays', {}))}"
        for name, measured in link.measured.items()
    )


def link_finding(link: DelayedLink, during: str) -> m.Finding:
    """The delayed link itself, measured while ``during`` ran over it: a row of its own."""
    return m.Finding(
        f"the delayed link (NFQUEUE holders), uplink {describe(link.directions['uplink'])}, "
        f"downlink {describe(link.directions['downlink'])}",
        "each direction a FIFO: no packet reordered or unseen by its holder, datagram loss within 4 sigma "
        "of the loss set, each datagram's delay within delay * (1 ± jitter) (+ 20 ms)",
        f"during {during}: {link_report(link)}",
        lost=", ".join(f"{name} {v.get('datagrams', {}).get('lost')}" for name, v in link.measured.items()),
        holds=link_honest(link),
        values={"link": link.measured},
    )


def link_honest(link: DelayedLink) -> bool:
    """Each direction a FIFO that loses only what its loss draws: no packet unseen by the holder or
    reordered, datagrams in order, their loss within 4 standard deviations of the binomial's mean, and
    every datagram's delay within delay * [1 - jitter, 1 + jitter] (plus 20 ms for the hosts)."""
    for name, d in link.directions.items():
        holder, datagrams = link.measured[name].get("holder", {}), link.measured[name].get("datagrams", {})
        if not holder or not datagrams or datagrams.get("sent") is None:
            return False
        sent = datagrams["sent"]
        spread = 4.0 * math.sqrt(sent * d.loss * (1.0 - d.loss))
        delays = datagrams["delays"]
        if (
            holder["unseen"] or holder["overflows"] or holder["reordered"] or datagrams["reordered"]
            or datagrams["duplicates"] or abs(datagrams["lost"] - d.loss * sent) > spread + 0.5
            or not delays.get("count")
            or delays["min_s"] < d.delay * (1 - d.jitter) - 1e-3
            or delays["max_s"] > d.delay * (1 + d.jitter) + 0.02
        ):  # fmt: skip
            return False
    return True


def delayed_link(s: TwoHostSuite, delay: float, seconds: float = 3.0) -> list[m.Finding]:
    """Every packet over the link held ``delay`` s (NFQUEUE, both ways) while the operator commands;
    ff_teleop as the suite runs it (its ``expected_link_delay``)."""
    robot = s["probe_robot"]
    start = {key: len(robot.observations[key]) for key in ("cmd", "status", TELEOP_READER)}
    with DelayedLink(s, LinkDirection(delay), LinkDirection(delay)) as link:
        s["probe_operator"].send(twist_line())
        t0 = s.mark("commanding")
        robot.wait_for_observation("cmd", int(seconds / m.CYCLE), timeout=seconds * 5 + 10)
        t1 = stop_commanding(s)
    wait_at_rest(s)
    obs = robot.observations
    received, stamps = m.twists(m.window(obs[TELEOP_READER][start[TELEOP_READER] :], t0, t1, column=1))
    latency = (received - stamps) * m.NS
    settle = t0 + int((delay + 0.3) * 1e9)
    _, values = m.commands(m.window(obs["cmd"][start["cmd"] :], settle, t1))
    sts = m.statuses(m.window(obs["status"][start["status"] :], settle, t1))
    stale = m.fraction([st[1] == m.COMMAND_STALE for st in sts])
    reasons = m.reason_kinds(st[2] for st in sts if st[1] == m.COMMAND_STALE)
    follows = delay + 0.002 < m.INCOMING_COMMAND_TIMEOUT
    return [
        m.Finding(
            f"delay {1e3 * delay:.0f} ms each way (NFQUEUE holder)",
            "a twist older than incoming_command_timeout by its stamp never moves the arm: "
            + ("arm follows" if follows else "arm halts"),
            f"twist latency median {1e3 * np.median(latency):.1f} ms, max {1e3 * latency.max():.1f} ms; "
            f"{100 * stale:.1f} % of cycles stale"
            + (f" ({'; '.join(reasons)})" if reasons else "")
            + f"; arm {'moving' if moving_fraction(values) > 0.5 else 'at rest'}; link: {link_report(link)}",
            holds=(
                (stale < 0.02 and moving_fraction(values) > 0.9)
                if follows
                else (stale == 1.0 and not m.moving(values).any())
            )
            and link_honest(link),
            values={"latency": latency, "stale_fraction": stale, "link": link.measured},
        )
    ]


def delayed_twist(s: TwoHostSuite, link: DelayedLink, seconds: float = 3.0) -> list[m.Finding]:
    """Over ``link`` (entered), ff_teleop's ``expected_link_delay`` its uplink's largest delay: the
    operator's twists move the arm, each taking effect at its stamp plus that delay — not before — and
    the command in effect is never stale."""
    expected = link.expected_delay
    reset_sim(s)
    robot = s["probe_robot"]
    start = {key: len(robot.observations[key]) for key in ("cmd", "status", TELEOP_READER)}
    t0 = start_commanding(s)
    robot.wait_for_observation("cmd", int(seconds / m.CYCLE), timeout=seconds * 5 + 10)
    t1 = stop_commanding(s)
    wait_at_rest(s, timeout=expected + 10.0)
    obs = {key: robot.observations[key][start[key] :] for key in start}
    sts = m.statuses(m.window(obs["status"], t0, None))
    first = next(st for st in sts if st[3] >= t0)  # ff_teleop's first cycle on one of these twists
    times, values = m.commands(m.window(obs["cmd"], t0, None))
    moved = int(times[m.moving(values)][0])
    effect = (first[0] - first[3]) * m.NS  # that cycle's time after the twist's stamp
    early = bool(m.moving(values)[times < first[3] + int((expected - m.CYCLE) * 1e9)].any())
    steady = [st for st in sts if first[0] + int(0.5e9) <= st[0] < t1]
    stale = m.fraction([st[1] == m.COMMAND_STALE for st in steady])
    kinds = m.reason_kinds(st[2] for st in steady if st[1] == m.COMMAND_STALE)
    reasons = f" ({'; '.join(kinds)})" if kinds else ""
    ages = np.array([(st[0] - st[3]) * m.NS for st in steady if st[1] != m.COMMAND_STALE])
    received, stamps = m.twists(m.window(obs[TELEOP_READER], t0, None, column=1))
    latency = (received - stamps) * m.NS
    _, running = m.commands(m.window(obs["cmd"], first[0] + int(0.5e9), t1))
    holds = (
        expected - m.CYCLE <= effect <= expected + m.INCOMING_COMMAND_TIMEOUT
        and not early
        and stale < 0.02
        and moving_fraction(running) > 0.9
        and len(ages) > 0
        and ages.max() <= expected + m.INCOMING_COMMAND_TIMEOUT
    )
    return [
        m.Finding(
            f"twists over the delayed link, uplink {describe(link.directions['uplink'])}, "
            f"expected_link_delay {expected:.3g} s",
            "each twist moves the arm at its stamp + expected_link_delay (not before); the command in "
            "effect is never stale (< 2 % of cycles, its age within expected_link_delay + "
            "incoming_command_timeout)",
            f"first twist in effect {effect:.3f} s after its stamp, the arm moving {(moved - t0) * m.NS:.3f} s "
            f"after the first was sent{' (moved EARLIER)' if early else ''}; {100 * stale:.1f} % of cycles stale{reasons}; "
            f"age of the command in effect median {np.median(ages) if len(ages) else math.nan:.3f} s, max "
            f"{ages.max() if len(ages) else math.nan:.3f} s; twists stamp to arrival on the robot host: "
            f"{distribution(delay_summary(latency))}",
            holds=holds,
            values={
                "effect": effect,
                "early": early,
                "stale_fraction": stale,
                "ages": ages,
                "latency": latency,
            },
        )
    ]


SPIN_RATE = math.radians(4.0)  # rad/s about the target's z axis, as test_link_partition's target
TRACK_TOLERANCE = (0.01, math.radians(3.0))  # m, rad: the capture tolerance until the grasp issue's lands


def silent_link_tracking(
    s: TwoHostSuite, link: DelayedLink, robot_model, seconds: float = 5.0
) -> list[m.Finding]:
    """Over ``link`` (entered): the target spinning, ``mode track`` sent over the uplink, then the operator
    silent for ``seconds``: ff_teleop's on-board loop holds the tool on its pose relative to the
    target (measured from ff_sim's joint states, base and target poses, by the robot model), moving
    with it, and never halts (no COMMAND_STALE)."""
    import pinocchio as pin

    from ff_kinematics import TargetSatellite

    robot, operator = s["probe_robot"], s["probe_operator"]
    still = [float(v) for v in robot.observations["target"][-1][4:11]]  # to put back afterwards
    # The target placed with its docking point on the tool (its grasp pose), spinning about its z axis.
    tool = pin.XYZQUATToSE3(robot_model.ee_pose(np.array(Q_START), np.array([0.0] * 6 + [1.0])))
    placed = tool * TargetSatellite.reference().grasp_placement.inverse()
    reset_sim(s, [*pin.SE3ToXYZQUAT(placed), *(placed.rotation @ np.array([0.0, 0.0, SPIN_RATE]))])
    mark = len(operator.lines)
    t_sent = s.mark("mode track sent")
    operator.send("mode track")
    line = operator.wait_for_line(r"^response mode ", timeout=4 * link.expected_delay + 30.0, after=mark)
    t_answer = int(line.split()[3])
    t_begin = s.mark("tracking, the operator silent")
    robot.wait(
        lambda: any(int(r[2]) > t_begin + int(seconds * 1e9) for r in robot.observations["js"][-5:]),
        seconds + 30.0,
        f"{seconds:g} s of tracking",
    )
    t_end = s.mark("tracking measured")
    mark = len(operator.lines)
    operator.send("mode jog")
    operator.wait_for_line(r"^response mode ", timeout=4 * link.expected_delay + 30.0, after=mark)
    reset_sim(s, [*still, 0.0, 0.0, 0.0])
    obs = robot.observations
    bases = {int(r[3]): np.array([float(v) for v in r[4:11]]) for r in obs["base"]}
    targets = {int(r[3]): np.array([float(v) for v in r[4:11]]) for r in obs["target"]}
    relative = []
    for r in m.window(obs["js"], t_begin, t_end):
        stamp = int(r[3])
        if stamp in bases and stamp in targets:
            tool = pin.XYZQUATToSE3(robot_model.ee_pose(np.array([float(v) for v in r[4:11]]), bases[stamp]))
            relative.append(pin.XYZQUATToSE3(targets[stamp]).inverse() * tool)
    offsets = [relative[0].inverse() * pose_ for pose_ in relative]
    position = max(float(np.linalg.norm(o.translation)) for o in offsets)
    angle = max(float(np.linalg.norm(pin.log3(o.rotation))) for o in offsets)
    sts = m.statuses(m.window(obs["status"], t_begin, t_end))
    stale = [st for st in sts if st[1] == m.COMMAND_STALE]
    _, values = m.commands(m.window(obs["cmd"], t_begin, t_end))
    followed = moving_fraction(values)
    target_turned = math.degrees(SPIN_RATE * (t_end - t_begin) * m.NS)
    holds = (
        len(relative) > 100
        and position < TRACK_TOLERANCE[0]
        and angle < TRACK_TOLERANCE[1]
        and not stale
        and followed > 0.9
    )
    texts = m.reason_kinds(st[2] for st in sts)
    return [
        m.Finding(
            f"tracking, the link silent {seconds:g} s, uplink {describe(link.directions['uplink'])}",
            f"the tool holds its pose on the spinning target's docking frame (within {1e3 * TRACK_TOLERANCE[0]:.0f} mm, "
            f"{math.degrees(TRACK_TOLERANCE[1]):.0f} deg) and moves with it; no COMMAND_STALE",
            f"tool off its pose relative to the target by at most {1e3 * position:.1f} mm, {math.degrees(angle):.2f} deg "
            f"while the target turned {target_turned:.1f} deg; arm moving in {100 * followed:.0f} % of cycles; "
            f"{len(stale)} stale cycles; status {'; '.join(texts)[:120]!r}; `mode track` answered "
            f"{(t_answer - t_sent) * m.NS:.2f} s after it was sent",
            holds=holds,
            values={"position": position, "angle": angle, "stale": len(stale), "followed": followed},
        )
    ]


def moving_fraction(values) -> float:
    return m.fraction(m.moving(values))


# ------------------------------------------------------------------------------------ services
def late_service_request(s: TwoHostSuite, request: str, seconds: float = 2.0) -> list[m.Finding]:
    """``pause true`` (or ``mode track``) sent during a partition: when it is executed."""
    operator, robot = s["probe_operator"], s["probe_robot"]
    name = request.split()[0]
    t_cut = s.partition()
    mark = len(operator.lines)
    time.sleep(0.2)
    operator.send(request)
    t_sent = s.mark(f"request {request}")
    time.sleep(seconds - 0.2)
    t_heal = s.heal()
    line = operator.wait_for_line(rf"^response {name} ", timeout=30.0, after=mark)
    _, _, sent, answered, success, *_ = line.split()
    late = (int(answered) - int(sent)) * m.NS
    observed = None
    if name == "pause":
        robot.wait(
            lambda: any(int(r[3]) == m.PAUSED for r in robot.observations["status"][-20:]), 10.0, "PAUSED"
        )
        observed = min(
            int(r[2]) for r in robot.observations["status"] if int(r[3]) == m.PAUSED and int(r[2]) > t_cut
        )
    undo = "pause false" if name == "pause" else "mode jog"
    mark = len(operator.lines)
    operator.send(undo)
    operator.wait_for_line(rf"^response {name} ", timeout=30.0, after=mark)
    executed = f"; ff_teleop PAUSED {m.fmt_ms((observed - t_heal) * m.NS)} after healing" if observed else ""
    return [
        m.Finding(
            f"`{request}` requested during a {seconds:g} s partition",
            "documented: a service request has no stamp; it is executed when it arrives",
            f"answered {late:.2f} s after it was sent ({m.fmt_ms((int(answered) - t_heal) * m.NS)} after healing, "
            f"success {success}){executed}",
            holds=True,
            values={"late": late, "after_heal": (int(answered) - t_heal) * m.NS, "sent": t_sent},
        )
    ]


# ------------------------------------------------------------------------- processes that fail
class ProcessFault:
    """One process frozen for ``seconds`` (SIGSTOP, SIGCONT) or killed and restarted, while the operator
    commands: ``effect`` (a predicate on the fault's ns) is awaited before it is brought back."""

    def __init__(self, s: TwoHostSuite, name: str, kill: bool, seconds: float, effect=None):
        self.kill, self.seconds = kill, seconds
        self.what = "SIGKILL, restart" if kill else f"SIGSTOP {seconds:g} s, SIGCONT"
        self.back_from = "the restart" if kill else "SIGCONT"
        robot = s["probe_robot"]
        start_commanding(s)
        wait_cycles(s, 50)
        self.t_fault = s.kill(name) if kill else s.freeze(name)
        if effect is not None:
            robot.wait(lambda: effect(self.t_fault), 10.0, f"the effect of the fault on {name}")
        time.sleep(seconds)
        if kill:
            s.start(name)
            if name == "probe_operator":  # a new station: discovered, then commanding again
                s[name].wait_for_line(r"twist_subscribers [1-9]", timeout=60.0)
                s[name].send(twist_line())
            self.t_back = s.mark(f"{name} restarted")
        else:
            self.t_back = s.thaw(name)
        robot.wait(lambda: _moving_after(robot, self.t_back), 30.0, "the arm commanded again")
        self.obs = robot.observations

    def finish(self, s: TwoHostSuite) -> None:
        stop_commanding(s)
        wait_at_rest(s)

    def resumed(self) -> float:
        """s from the process being back to the first moving joint command."""
        moved = min(
            int(r[2]) for r in self.obs["cmd"] if int(r[2]) > self.t_back and any(float(v) for v in r[3:])
        )
        return (moved - self.t_back) * m.NS


def freeze_sim(s: TwoHostSuite, seconds: float = 1.0, kill: bool = False) -> list[m.Finding]:
    """ff_sim frozen or killed and restarted: ff_teleop halts on stale state."""
    robot = s["probe_robot"]
    fault = ProcessFault(s, "ff_sim", kill, seconds, lambda t: _halted_since(robot, t))
    fault.finish(s)
    obs, t_fault, t_back = fault.obs, fault.t_fault, fault.t_back
    # The last joint state ff_sim published before it stopped (a signal lands when it lands: ff_sim may
    # publish after t_fault, and a sample may reach ff_teleop and not yet the probe), received on the robot
    # host — or, where the probe got it only by a repair after SIGCONT, when it was published.
    stopped = t_fault + int(seconds / 2 * 1e9)  # before any restart or thaw
    last = max((r for r in obs["js"] if int(r[2]) < stopped), key=lambda r: int(r[2]))
    last_state = int(last[1]) if int(last[1]) < stopped else int(last[2])
    # Until ff_sim publishes again (its own publish time: a restarted one publishes before it says it is ready).
    back = min((int(r[2]) for r in obs["js"] if int(r[2]) > last_state + int(0.05e9)), default=t_back)
    times, values = m.commands(m.window(obs["cmd"], last_state, back))
    halt_latency = (times[~m.moving(values)][0] - last_state) * m.NS
    late = m.moving(values) & (times > last_state + m.HALT_BOUND * 1e9)
    sts = [st for st in m.statuses(m.window(obs["status"], last_state, t_back)) if st[1] == m.COMMAND_STALE]
    reason = sts[0][2] if sts else "(none)"
    resume = fault.resumed()
    return [
        m.Finding(
            f"ff_sim {fault.what}",
            f"ff_teleop halts within state_timeout + one cycle ({m.fmt_ms(m.HALT_BOUND)}) of the last joint state's arrival",
            f"halted {m.fmt_ms(halt_latency)} after the last joint state ({reason!r}); commanded again "
            f"{m.fmt_ms(resume)} after {fault.back_from}",
            holds=halt_latency <= m.HALT_BOUND
            and not late.any()
            and ("joint_states" in reason or "base_pose" in reason),
            values={"halt_latency": halt_latency, "resume": resume},
        )
    ]


def _halted_since(robot, t_ns: int) -> bool:
    rows = [r for r in robot.observations["cmd"][-20:] if int(r[2]) > t_ns]
    return len(rows) >= 5 and not any(float(v) for r in rows[-5:] for v in r[3:])


def freeze_teleop(s: TwoHostSuite, seconds: float = 1.0, kill: bool = False) -> list[m.Finding]:
    """ff_teleop frozen or killed and restarted: ff_sim stops the joints after its command_timeout."""
    robot = s["probe_robot"]

    def joints_stopped(t_fault):
        rows = [r for r in robot.observations["js"][-10:] if int(r[2]) > t_fault]
        return len(rows) >= 5 and not any(float(v) for r in rows[-5:] for v in r[11:18])

    fault = ProcessFault(s, "ff_teleop", kill, max(0.0, seconds - m.SIM_COMMAND_TIMEOUT), joints_stopped)
    fault.what = "SIGKILL, restart" if kill else f"SIGSTOP {seconds:g} s, SIGCONT"
    fault.finish(s)
    obs = fault.obs
    # The last joint command's arrival on the robot host (ff_sim's copy arrives alike). Only a moving one
    # leaves the stop to ff_sim's watchdog: a halt (ff_teleop judged a state stale at that instant) stops
    # the joints itself.
    last = max((r for r in obs["cmd"] if int(r[2]) < fault.t_fault + int(0.05e9)), key=lambda r: int(r[1]))
    last_command, moving = int(last[1]), any(float(v) for v in last[3:])
    stopped = min(
        int(r[2]) for r in obs["js"] if int(r[2]) > last_command and not any(float(v) for v in r[11:18])
    )
    latency = (stopped - last_command) * m.NS
    resume = fault.resumed()
    after = m.statuses(m.window(obs["status"], fault.t_back, fault.t_back + int(resume * 1e9)))
    first = after[0][2] if after else ""
    return [
        m.Finding(
            f"ff_teleop {fault.what}",
            f"ff_sim stops the joints within its command_timeout + two steps ({m.fmt_ms(m.SIM_STOP_BOUND)}) of "
            "the last command's arrival (the first step past the timeout, its timer up to a step late)",
            f"joints stopped {m.fmt_ms(latency)} after the last command; commanded again "
            f"{m.fmt_ms(resume)} after {fault.back_from}"
            + (f" (first status {first!r})" if first else "")
            + ("" if moving else "; its last command was a halt: the watchdog was not exercised"),
            holds=moving and latency <= m.SIM_STOP_BOUND,
            values={"stop_latency": latency, "resume": resume, "moving": moving},
        )
    ]


def freeze_kinematics(s: TwoHostSuite, seconds: float = 1.0, kill: bool = False) -> list[m.Finding]:
    """ff_kinematics frozen or killed and restarted: ff_teleop (which computes J* itself) goes on."""
    robot = s["probe_robot"]
    fault = ProcessFault(s, "ff_kinematics", kill, seconds)
    robot.wait(
        lambda: any(int(r[1]) > fault.t_back for r in robot.observations["manip"][-5:]), 30.0, "J* again"
    )
    fault.finish(s)
    obs = fault.obs
    sts = m.statuses(m.window(obs["status"], fault.t_fault, fault.t_back))
    stale = m.fraction([st[1] == m.COMMAND_STALE for st in sts])
    reasons = m.reason_kinds(st[2] for st in sts if st[1] == m.COMMAND_STALE)
    back = (min(int(r[1]) for r in obs["manip"] if int(r[1]) > fault.t_back) - fault.t_back) * m.NS
    return [
        m.Finding(
            f"ff_kinematics {fault.what}",
            "ff_teleop unaffected (0 cycles halted); J* published again after it is back",
            f"{100 * stale:.1f} % of ff_teleop's cycles halted meanwhile"
            + (f" ({'; '.join(reasons)})" if reasons else "")
            + f"; J* again {m.fmt_ms(back)} after {fault.back_from}",
            holds=stale == 0.0,
            values={"stale_fraction": stale, "resume": back},
        )
    ]


def freeze_operator(s: TwoHostSuite, seconds: float = 1.0, kill: bool = False) -> list[m.Finding]:
    """The operator station frozen or killed and restarted while commanding."""
    robot = s["probe_robot"]
    fault = ProcessFault(s, "probe_operator", kill, seconds, lambda t: _halted_since(robot, t))
    fault.finish(s)
    _, last = last_arrival(fault.obs, fault.t_fault, fault.t_back)
    times, values = m.commands(m.window(fault.obs["cmd"], last, fault.t_back))
    latency = (times[~m.moving(values)][0] - last) * m.NS
    resume = fault.resumed()
    return [
        m.Finding(
            f"operator station {fault.what}",
            f"joint commands zero within {m.fmt_ms(m.STOP_BOUND)} of the last twist's arrival",
            f"zero {m.fmt_ms(latency)} after the last twist; commanded again {m.fmt_ms(resume)} after {fault.back_from}",
            holds=latency <= m.STOP_BOUND,
            values={"stop_latency": latency, "resume": resume},
        )
    ]


def planner_request_fails(
    s: TwoHostSuite, kill: bool, action: bool, timeout: float = 25.0
) -> list[m.Finding]:
    """``ff optimize`` from the operator host; ff_planner frozen or killed in the middle of the request:
    the client gets a failure or its timeout, never a hang. A restarted planner answers the next."""
    args = ["optimize", "--json", "--plots", "", "--timeout", str(timeout)]
    command = s.hosts.operator.command(
        [sys.executable, "-m", "ff_bringup.cli", *args, *([] if action else ["--no-progress"])]
    )
    t_sent = s.mark("ff optimize sent")
    busy = tree_cpu(s["ff_planner"].pid)
    client = subprocess.Popen(command, env=s.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # In the middle of the request: once the planner and its worker have computed 1 s for it.
    s["ff_planner"].wait(
        lambda: tree_cpu(s["ff_planner"].pid) > busy + 1.0 or client.poll() is not None,
        timeout + 60.0,
        "the planner computing",
    )
    t_fault = s.kill("ff_planner") if kill else s.freeze("ff_planner")
    try:
        _, err = client.communicate(timeout=timeout + 30.0)
        hung = False
    except subprocess.TimeoutExpired:
        client.kill()
        _, err = client.communicate()
        hung = True
    t_done = s.mark("ff optimize returned")
    if kill:
        s.start("ff_planner")
    else:
        s.thaw("ff_planner")
    waited = (t_done - t_sent) * m.NS
    verdict = (err.strip().replace("\r", "\n").splitlines() or ["(nothing)"])[-1][:100]
    what = "SIGKILL" if kill else "SIGSTOP"
    interface = "action" if action else "service"
    in_the_middle = "no service" not in verdict and "no action server" not in verdict
    holds = not hung and client.returncode != 0 and waited <= timeout + 10.0 and in_the_middle
    return [
        m.Finding(
            f"ff_planner {what} in the middle of a request ({interface})",
            f"the client fails or times out (--timeout {timeout:g} s), never hangs",
            f"client returned {client.returncode} after {waited:.1f} s: {verdict!r}",
            holds=holds,
            values={"returncode": client.returncode, "waited": waited, "fault": t_fault},
        )
    ]


def tree_cpu(pid: int) -> float:
    """CPU seconds of a process and all its descendants (the planner's worker processes)."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as stat:
                    fields = stat.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            children.setdefault(int(fields[1]), []).append(int(entry))
    total, todo = 0.0, [pid]
    while todo:
        current = todo.pop()
        try:
            with open(f"/proc/{current}/stat") as stat:
                fields = stat.read().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except OSError:
            pass
        todo += children.get(current, [])
    return total


def planner_answers_after_restart(s: TwoHostSuite, timeout: float = 300.0) -> list[m.Finding]:
    args = ["optimize", "--json", "--plots", "", "--no-progress", "--timeout", str(timeout),
            "--max-iterations", "1", "--samples", "0"]  # a light request: the answer, not the optimum  # fmt: skip
    command = s.hosts.operator.command([sys.executable, "-m", "ff_bringup.cli", *args])
    started = time.monotonic()
    done = subprocess.run(command, env=s.env, capture_output=True, text=True, timeout=timeout + 30.0)
    took = time.monotonic() - started
    ok = done.returncode == 0 and '"success": true' in done.stdout
    return [
        m.Finding(
            "ff_planner restarted after SIGKILL",
            "it rejoins: the next request from the operator host is answered",
            f"answered in {took:.1f} s (exit {done.returncode})",
            holds=ok,
            values={"took": took},
        )
    ]


# ------------------------------------------------------------------------------ the recorders
def recorded_values(bag, topic: str) -> list[int]:
    from ff_bag.messages import decoded_messages

    return [message.data for t, _, message in decoded_messages(bag, [topic]) if t == topic]


def sequence_gaps(bag, topics) -> dict[str, int]:
    """Per topic, DDS publication sequence numbers missing between consecutive recorded ones (a writer
    that restarted begins again at 1: only increasing runs count)."""
    from ff_bag.reader import BagReader

    gaps = {}
    with BagReader(bag) as reader:
        last: dict[str, int] = {}
        for record in reader.messages(topics):
            previous = last.get(record.topic)
            if previous is not None and record.sequence > previous:
                gaps[record.topic] = gaps.get(record.topic, 0) + record.sequence - previous - 1
            gaps.setdefault(record.topic, 0)
            last[record.topic] = record.sequence
    return gaps


LOCAL_TOPICS = (
    "/joint_states",
    "/base_pose",
    "/target_pose",
    "/joint_velocity_commands",
    "/ff_teleop/status",
)


def recorded_everything(s: TwoHostSuite, faults: str) -> list[m.Finding]:
    """Stop the sequence publishers, then the recorders; count what each bag is missing."""
    for name in ("probe_robot", "probe_view"):
        s[name].send("seq_end")
    ended = [
        s[name].wait_for_line("^sequence_ended", timeout=60.0).split()
        for name in ("probe_robot", "probe_view")
    ]
    robot_sent, operator_sent = (int(words[2]) for words in ended)
    acknowledged = all(words[3] == "True" for words in ended)
    received_by_view = {int(r[3]) for r in s["probe_view"].observations["seq"]}
    received_by_robot = {int(r[3]) for r in s["probe_robot"].observations["seq"]}
    for name in ("recorder_robot", "recorder_operator"):
        s.stop(name)
    robot_bag, operator_bag = s.workdir / "bag_robot", s.workdir / "bag_operator"
    in_robot = recorded_values(robot_bag, "/faults/robot_seq")
    in_operator = set(recorded_values(operator_bag, "/faults/robot_seq"))
    own_operator = recorded_values(operator_bag, "/faults/operator_seq")
    lost_robot = m.lost_sequence_numbers(in_robot, robot_sent)
    lost_operator = m.lost_sequence_numbers(own_operator, operator_sent)
    missed = len(received_by_view - in_operator)
    # The robot host's recorder likewise keeps every operator number that reached the robot host.
    missed_robot = len(received_by_robot - set(recorded_values(robot_bag, "/faults/operator_seq")))
    across = m.lost_sequence_numbers(in_operator, robot_sent)
    gaps = sequence_gaps(robot_bag, LOCAL_TOPICS)
    lost = lost_robot + lost_operator + missed + missed_robot  # each a count >= 0
    return [
        m.Finding(
            f"recorders through {faults}",
            "robot host's bag: every message published on the robot host; operator host's bag: every "
            "message it received",
            f"all acknowledged: {acknowledged}; robot bag: {lost_robot} of {robot_sent} robot sequence numbers missing, DDS sequence gaps on "
            f"the robot's own topics {sum(gaps.values())} ({', '.join(f'{k} {v}' for k, v in gaps.items() if v) or 'none'}), "
            f"{missed_robot} of the {len(received_by_robot)} operator messages the robot host received missing; "
            f"operator bag: {lost_operator} of {operator_sent} of "
            f"its own missing, {missed} of the {len(received_by_view)} robot messages the operator host "
            f"received missing (its bag has {robot_sent - across} of the {robot_sent} robot numbers)",
            lost=f"{lost}",
            holds=lost == 0 and acknowledged,
            values={
                "lost_robot": lost_robot,
                "lost_operator": lost_operator,
                "missed": missed,
                "missed_robot": missed_robot,
                "gaps": gaps,
                "robot_sent": robot_sent,
                "operator_sent": operator_sent,
                "across": across,
            },
        )
    ]


def freeze_recorder(s: TwoHostSuite, name: str, seconds: float = 1.0) -> None:
    """SIGSTOP, then SIGCONT: what it lost shows in :func:`recorded_everything` at the end."""
    s.freeze(name)
    time.sleep(seconds)
    s.thaw(name)


FLUSH_PERIOD = 0.1  # s, ff record's default --flush-period


def kill_recorder(s: TwoHostSuite, host: str) -> list[m.Finding]:
    """SIGKILL a recorder; `ff bag recover` its bag; the robot sequence numbers it lost before the kill
    must be those of at most one flush period. A new recorder is started in its place."""
    name = f"recorder_{host}"
    bag = s.workdir / f"bag_{host}"
    time.sleep(1.0)  # recording
    t_kill = s.kill(name)
    recovered = s.workdir / f"bag_{host}_recovered"
    done = subprocess.run(
        [sys.executable, "-m", "ff_bringup.cli", "bag", "recover", str(bag), "-o", str(recovered)],  # every file
        capture_output=True, text=True, env=s.env, timeout=120,
    )  # fmt: skip
    from ff_bag.reader import BagReader

    with BagReader(recovered) as reader:
        last = max((rec.publish_time for rec in reader.messages(["/faults/robot_seq"])), default=0)
    # Robot sequence numbers published before the kill, but after the last one recovered: lost.
    own = "/faults/robot_seq" if host == "robot" else "/faults/operator_seq"
    with BagReader(recovered) as reader:
        own_last = max((rec.publish_time for rec in reader.messages([own])), default=0)
    lost_window = (t_kill - own_last) * m.NS
    spec = python_module(f"{name}_after_kill", host, "ff_bringup.cli", "ff record: ready",
                         "record", "-o", str(s.workdir / f"bag_{host}_after_kill"), "--all", *RECORD_SPLIT,
                         observer=True)  # fmt: skip
    s.specs[spec.name] = spec
    s.start(spec.name)
    return [
        m.Finding(
            f"{host} host's recorder SIGKILL, `ff bag recover`",
            f"the recovered bag loses at most one flush period ({m.fmt_ms(FLUSH_PERIOD)}) before the kill",
            f"`ff bag recover` exit {done.returncode}; its own sequence numbers end {m.fmt_ms(lost_window)} "
            f"before the kill; a new recorder started",
            holds=done.returncode == 0 and lost_window <= FLUSH_PERIOD + 1.0 / 100.0 and last > 0,
            values={"lost_window": lost_window, "recover": done.stdout},
        )
    ]
