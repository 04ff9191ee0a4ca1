"""The console server's security rules, with real sockets, and its ROS-free core's examples.

The server (ff_console.server) runs in this process with a recording ``on_command``; each rule is driven
from outside as an attacker or a broken client would: no or a wrong token, another site's Origin, a
DNS-rebinding page's Host, duplicated headers, paths out of the web root or too long, a huge frame, a
number beyond a double, a flood, a second console fighting for the arm. The Foxglove server's rules run
against console_node as a process, counted on a ROS subscriber of this process: the rate per client
across 50 channels, one commanding client across the page and Foxglove, view-only by default.
"""

import doctest
import http.client
import importlib
import json
import logging
import time
import urllib.error
import urllib.request

import pytest
from hypothesis import given
from hypothesis import strategies as st
from websockets.exceptions import ConnectionClosedError, InvalidStatus
from websockets.sync.client import connect

from ff_console.protocol import Limits, Twist
from ff_console.server import TWIST_BURST, ConsoleServer
from hostile import generated
from ros_helpers import NodeProcess, wait_until

TWIST = json.dumps({"type": "twist", "linear": [0.01, 0, 0], "angular": [0, 0, 0], "frame": "world"})


@pytest.fixture
def server(tmp_path):
    (tmp_path / "index.html").write_text("<!doctype html><title>console</title>")
    (tmp_path / ".secret").write_text("hidden")
    (tmp_path.parent / "outside.txt").write_text("outside")
    commands = []
    server = ConsoleServer(
        tmp_path, "127.0.0.1", 0, Limits(0.1, 0.1), lambda c, m: commands.append((c, m)), token="s3cret"
    )
    server.start()
    server.commands = commands
    yield server
    server.stop()


def url(server, path: str) -> str:
    return f"http://127.0.0.1:{server.port}{path}"


def ws(server, query: str = "?token=s3cret", **kwargs):
    return connect(f"ws://127.0.0.1:{server.port}/ws{query}", open_timeout=5, **kwargs)


def replies(socket, count: int) -> list[dict]:
    return [json.loads(socket.recv(timeout=5)) for _ in range(count)]


UPGRADE = [
    ("Upgrade", "websocket"),
    ("Connection", "Upgrade"),
    ("Sec-WebSocket-Key", "dGhlIHNhbXBsZSBub25jZQ=="),
    ("Sec-WebSocket-Version", "13"),
]


def raw_request(port: int, path: str, headers: list[tuple[str, str]]) -> tuple[int, bytes]:
    """(status, body) of a GET with exactly ``headers`` (duplicates and a forged Host included)."""
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        connection.putrequest("GET", path, skip_host=True, skip_accept_encoding=True)
        for name, value in headers:
            connection.putheader(name, value)
        connection.endheaders()
        response = connection.getresponse()
        return response.status, response.read() if response.status != 101 else b""
    finally:
        connection.close()


@pytest.fixture
def no_traceback(caplog):
    """Fails the test if the server logged an error with a traceback (a 500, a 1011 close)."""
    caplog.set_level(logging.INFO, logger="ff_console.server")
    yield
    assert not [r for r in caplog.records if r.exc_info or r.levelno >= logging.ERROR], caplog.text


def test_page_is_served_with_a_content_security_policy(server):
    with urllib.request.urlopen(url(server, "/")) as response:
        assert response.status == 200
        assert response.headers["Content-Type"].startswith("text/html")
        assert "default-src 'self'" in response.headers["Content-Security-Policy"]
        assert b"<title>console</title>" in response.read()


@pytest.mark.parametrize(
    "path", ["/../outside.txt", "/%2e%2e/outside.txt", "/.secret", "/nothing.js", "/a/../../outside.txt"]
)
def test_nothing_outside_the_web_root_is_served(server, path):
    with pytest.raises(urllib.error.HTTPError) as error:
        urllib.request.urlopen(url(server, path))
    assert error.value.code == 404


@pytest.mark.parametrize("query", ["", "?token=wrong", "?token="])
def test_websocket_needs_the_token(server, query):
    with pytest.raises(InvalidStatus) as error:
        ws(server, query)
    assert error.value.response.status_code == 401


def test_websocket_from_another_site_is_refused(server):
    with pytest.raises(InvalidStatus) as error:
        ws(server, origin="http://evil.example")
    assert error.value.response.status_code == 403
    with ws(server, origin=f"http://127.0.0.1:{server.port}") as socket:  # the page's own origin
        socket.send(TWIST)
        wait_until(lambda: server.commands, 5, "the server thread to take the twist")
    assert [type(m) for _, m in server.commands] == [Twist]


def test_malformed_messages_are_answered_and_the_connection_survives(server):
    with ws(server) as socket:
        for text in ["{", "[]", '{"type": "shutdown"}', '{"type": "pause", "paused": "yes"}', b"\x00\x01"]:
            socket.send(text)
        reasons = [r["reason"] for r in replies(socket, 5)]
        expected = (
            "not JSON",
            "a message must be a JSON object",
            "unknown message type 'shutdown'",
            "pause: paused",
            "binary frames",
        )
        assert all(reason.startswith(start) for reason, start in zip(reasons, expected, strict=True)), reasons
        socket.send(TWIST)
        wait_until(lambda: server.commands, 5, "the server thread to take the twist")
    assert len(server.commands) == 1


def test_a_huge_frame_closes_only_that_connection(server):
    with ws(server) as socket, pytest.raises(ConnectionClosedError) as closed:
        socket.send("x" * 200_000)
        socket.recv(timeout=5)
    assert closed.value.rcvd.code == 1009  # message too big
    with ws(server) as socket:
        socket.send("{")
        assert replies(socket, 1)[0]["type"] == "rejected"


def test_a_flood_of_twists_is_rate_limited(server):
    with ws(server) as socket:
        for _ in range(200):
            socket.send(TWIST)
        rejected = 0
        while True:
            try:
                message = json.loads(socket.recv(timeout=1))
            except TimeoutError:
                break
            # the connection's limit or the console's (the same rate: which of the two buckets runs out
            # first is a matter of microseconds between their clock readings)
            assert "rate" in message["reason"], message
            rejected += 1
    accepted = len(server.commands)
    assert accepted + rejected == 200
    assert TWIST_BURST <= accepted < 100  # the burst, then 100/s for the time the flood took


def test_one_console_at_a_time_commands_the_arm(server):
    with ws(server) as first, ws(server) as second:
        first.send(TWIST)
        second.send(TWIST)
        assert "another console" in replies(second, 1)[0]["reason"]


PAGE_AND_SOCKET = [("/", []), ("/app.js", []), ("/ws?token=s3cret", UPGRADE)]


@pytest.mark.parametrize("path,extra", PAGE_AND_SOCKET, ids=["page", "asset", "websocket"])
def test_a_dns_rebinding_page_is_refused(server, no_traceback, path, extra):
    """The rebinding page's requests name its own host (and origin), though they reach 127.0.0.1."""
    evil = f"evil.example:{server.port}"
    status, body = raw_request(server.port, path, [("Host", evil), ("Origin", f"http://{evil}"), *extra])
    assert status == 421 and b"is not this console" in body and len(body) < 500
    status, _ = raw_request(server.port, path, [("Host", evil), *extra])
    assert status == 421
    assert server.commands == []


@pytest.mark.parametrize("path,extra", PAGE_AND_SOCKET, ids=["page", "asset", "websocket"])
@pytest.mark.parametrize(
    "origin",
    [
        "http://evil.example:{port}",
        "https://127.0.0.1:{port}",  # another scheme is another origin
        "http://127.0.0.1:{other}",  # another port too
        "http://127.0.0.1",  # port 80
        "null",  # a sandboxed frame or a file:// page
        "http://127.0.0.1:{port}/path",
    ],
)
def test_another_origin_is_refused_with_a_good_host(server, no_traceback, path, extra, origin):
    origin = origin.format(port=server.port, other=server.port + 1)
    status, body = raw_request(
        server.port, path, [("Host", f"127.0.0.1:{server.port}"), ("Origin", origin), *extra]
    )
    assert status == 403 and b"is not this console's page" in body


@pytest.mark.parametrize("host", ["127.0.0.1", "localhost", "[::1]", "LOCALHOST"])
def test_the_consoles_own_names_and_origins_are_served(server, no_traceback, host):
    authority = f"{host}:{server.port}"
    status, body = raw_request(server.port, "/", [("Host", authority), ("Origin", f"http://{authority}")])
    assert status == 200 and b"<title>console</title>" in body
    status, _ = raw_request(server.port, "/ws?token=s3cret", [("Host", authority), *UPGRADE])
    assert status == 101


@pytest.mark.parametrize("name", ["Host", "Origin"])
@pytest.mark.parametrize("path,extra", PAGE_AND_SOCKET, ids=["page", "asset", "websocket"])
def test_duplicate_host_or_origin_is_a_400(server, no_traceback, name, path, extra):
    own = f"127.0.0.1:{server.port}"
    value = own if name == "Host" else f"http://{own}"
    headers = [("Host", own)] if name == "Origin" else []
    status, body = raw_request(server.port, path, [*headers, (name, value), (name, value), *extra])
    assert status == 400 and b"more than once" in body


@pytest.mark.parametrize(
    "path",
    ["/a" * 4000, "/" + "a" * 1000, "/" + "/".join(["x" * 250] * 8), "/ws" + "/x" * 4000],
    ids=["4000 segments", "a 1000-character name", "8 names of 250", "4000 segments after /ws"],
)
def test_oversized_paths_get_a_4xx(server, no_traceback, path):
    status, body = raw_request(server.port, path, [("Host", f"127.0.0.1:{server.port}")])
    assert status in (404, 414) and len(body) < 500
    with urllib.request.urlopen(url(server, "/")) as response:  # still serving
        assert response.status == 200


_NAMES = [
    "127.0.0.1",
    "localhost",
    "[::1]",
    "LocalHost",
    "evil.example",
    "127.0.0.1.evil.example",
    "[::2]",
    "",
]
_PRINTABLE = st.characters(min_codepoint=0x21, max_codepoint=0x7E)


@st.composite
def authorities(draw, port: int) -> str:
    """A Host-like value: one of the console's names or another, with its port, another or none; or any
    printable text."""
    if draw(st.booleans()):
        return draw(st.text(_PRINTABLE, min_size=1, max_size=40))
    name = draw(st.sampled_from(_NAMES))
    suffix = draw(st.sampled_from([f":{port}", f":{port + 1}", ":80", "", ":", f":{port}x"]))
    return name + suffix


@generated(quick=30, exhaustive=1000)
@given(data=st.data())
def test_generated_hosts_and_origins_are_served_only_when_they_name_the_console(server, data):
    """The oracle, written here: Host (any case) is one of the console's three loopback names with its
    port, and the Origin, if any, is ``http://`` and such a Host."""
    allowed = {f"{name}:{server.port}" for name in ("127.0.0.1", "localhost", "[::1]")}
    host = data.draw(authorities(server.port), "host")
    origin = data.draw(
        st.one_of(
            st.none(),
            st.builds(
                lambda scheme, authority: scheme + authority,
                st.sampled_from(["http://", "https://", "ws://", ""]),
                authorities(server.port),
            ),
        ),
        "origin",
    )
    headers = [("Host", host)] + ([("Origin", origin)] if origin is not None else [])
    status, _ = raw_request(server.port, "/", headers)
    own = host.lower() in allowed and (
        origin is None or (origin.startswith("http://") and origin[7:].lower() in allowed)
    )
    assert status == (200 if own else 421 if host.lower() not in allowed else 403), (host, origin, status)


def test_a_number_beyond_a_double_is_rejected_and_the_connection_kept(server, no_traceback):
    huge = "1" + "0" * 400  # 10**400: a JSON integer that no double holds
    with ws(server) as socket:
        for field in ("linear", "angular"):
            other = "angular" if field == "linear" else "linear"
            socket.send(
                f'{{"type": "twist", "{field}": [{huge}, 0, 0], "{other}": [0, 0, 0], "frame": "ee"}}'
            )
            reply = replies(socket, 1)[0]
            assert reply["type"] == "rejected" and "too large" in reply["reason"] and field in reply["reason"]
        socket.send(TWIST)
        wait_until(lambda: server.commands, 5, "the server thread to take the twist")
    assert [type(m) for _, m in server.commands] == [Twist]


def test_console_refuses_the_network_without_expose():
    process = NodeProcess.ff("console", "--host", "0.0.0.0", "--port", "0", "--no-foxglove")
    assert process.process.wait(60) == 2
    process.wait_for_line(r"needs expose:=true \(ff console --expose\), and it then takes a token", 5)


@pytest.mark.parametrize("module", ["protocol", "scene"])
def test_docstring_examples_run(module):
    result = doctest.testmod(importlib.import_module(f"ff_console.{module}"))
    assert result.attempted > 0 and result.failed == 0


# ------------------------------------------------------------------ the console as a process: Foxglove
@pytest.fixture(scope="module")
def consoles():
    """Two console_nodes: one whose Foxglove clients may command (foxglove_teleop), one as by default;
    and this process's rclpy node counting what reaches /ff_teleop/twist_cmds."""
    import rclpy
    from geometry_msgs.msg import TwistStamped

    common = ("-p", "port:=0", "-p", "foxglove_port:=0")
    teleop = NodeProcess.ros_node("ff_console", "console_node", *common, "-p", "foxglove_teleop:=true")
    viewer = NodeProcess.ros_node("ff_console", "console_node", *common, "-r", "__ns:=/viewer")
    rclpy.init()
    node = rclpy.create_node("console_server_probe")
    twists: list = []
    node.create_subscription(TwistStamped, "/ff_teleop/twist_cmds", twists.append, 5000)
    try:
        state = {"node": node, "twists": twists, "teleop": teleop, "viewer": viewer}
        for name, process in (("teleop", teleop), ("viewer", viewer)):
            line = process.wait_for_line(r"Foxglove .*on ws://", 60)
            state[f"{name}_foxglove"] = int(line.rsplit(":", 1)[1])
            state[f"{name}_page"] = int(line.split("console at http://127.0.0.1:")[1].split("/")[0])
        yield state
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        for process in (teleop, viewer):
            assert process.stop() == 0
            assert "Traceback" not in "".join(process.lines), "".join(process.lines)


def twist_bytes(angular_z: float) -> bytes:
    from geometry_msgs.msg import Twist as RosTwist
    from rclpy.serialization import serialize_message

    twist = RosTwist()
    twist.angular.z = angular_z
    return serialize_message(twist)


def advertise(client, ids, encoding: str = "cdr") -> None:
    client.receive(lambda: client.server_info, 10, "serverInfo")
    channel = {"topic": "/cmd_vel", "encoding": encoding, "schemaName": "geometry_msgs/msg/Twist"}
    client.send_json({"op": "advertise", "channels": [{"id": i, **channel} for i in ids]})


def marked(state, client, channel: int, value: float, timeout: float = 20.0, encoding: str = "cdr") -> None:
    """Send a twist of angular.z ``value`` at each poll until one reaches ROS: a client's messages are
    handled in order, so all it sent before have been handled by then."""
    from ros_helpers import spin_until

    def arrived() -> bool:
        payload = twist_bytes(value) if encoding == "cdr" else json.dumps({"angular": {"z": value}}).encode()
        client.publish(channel, payload)
        return any(m.twist.angular.z == value for m in state["twists"])

    spin_until(state["node"], arrived, timeout, f"a twist of {value} through the console")


def test_fifty_foxglove_channels_publish_within_one_clients_rate(consoles):
    """The issue's attack: 50 /cmd_vel channels of one client, 20 twists each at once (1,000). Over any
    interval the console publishes at most the burst and the rate times its length, whatever the
    channels (counted on this process's subscriber, stamps of the console's clock); channels beyond
    MAX_CLIENT_CHANNELS are refused at their advertisement."""
    from ff_console.nodes.foxglove_bridge import CLIENT_BURST, CLIENT_RATE, MAX_CLIENT_CHANNELS
    from foxglove_client import FoxgloveClient

    client = FoxgloveClient(consoles["teleop_foxglove"])
    try:
        advertise(client, range(1, 51))
        assert "clientPublish" in client.server_info["capabilities"]
        marked(consoles, client, 1, 0.015)  # the path to this process's subscriber is up (discovery)
        payload = twist_bytes(0.01)
        began = time.monotonic()
        for _ in range(20):
            for channel in range(1, 51):
                client.publish(channel, payload)
        marked(consoles, client, 1, 0.02)
        flood = [m for m in consoles["twists"] if m.twist.angular.z == 0.01]
        stamps = sorted(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in flood)
        assert flood  # the limit let some through: the count is of a live path (the markers took tokens)
        # stamps are taken just after the limit lets a twist through: 0.1 s of slack for a thread
        # preempted between the two on this loaded machine (before: 910 in 1.04 s)
        jitter = 0.1
        assert len(flood) <= CLIENT_BURST + CLIENT_RATE * (stamps[-1] - stamps[0] + jitter) + 1, (
            len(flood),
            stamps,
        )
        assert len(flood) <= CLIENT_BURST + CLIENT_RATE * (time.monotonic() - began) + 1
        assert len(flood) < 1000
        client.receive(
            lambda: any(
                f"at most {MAX_CLIENT_CHANNELS} twist channels" in m["message"] for m in client.statuses
            ),
            10,
            f"the refusal of channel {MAX_CLIENT_CHANNELS + 1}",
        )
    finally:
        client.close()


def test_one_commanding_client_across_the_page_and_foxglove(consoles):
    """Whoever twisted last within CONTROL_HOLD commands; the other is told why (page: a rejected
    message; Foxglove: a status), and nothing of it is published."""
    from ff_console.server import CONTROL_HOLD
    from foxglove_client import FoxgloveClient
    from ros_helpers import spin_until

    client = FoxgloveClient(consoles["teleop_foxglove"])
    page = connect(f"ws://127.0.0.1:{consoles['teleop_page']}/ws?stream=0", open_timeout=10)

    def page_twist(value: float) -> str:
        return json.dumps({"type": "twist", "linear": [0, 0, 0], "angular": [0, 0, value], "frame": "world"})

    def page_until_published(value: float) -> None:
        def arrived() -> bool:
            page.send(page_twist(value))
            return any(m.twist.angular.z == value for m in consoles["twists"])

        spin_until(consoles["node"], arrived, 20, f"the page's twist {value} on ROS")

    try:
        advertise(client, [1])
        marked(consoles, client, 1, 0.03)  # the Foxglove client commands
        page.send(page_twist(0.04))
        reply = json.loads(page.recv(timeout=10))
        assert reply["type"] == "rejected" and "another console (Foxglove client" in reply["reason"], reply
        # the Foxglove client has stopped: after the hold the page takes over, and Foxglove is refused
        stopped = time.monotonic()
        page_until_published(0.04)
        assert time.monotonic() - stopped >= CONTROL_HOLD * 0.9
        before = len(client.statuses)
        client.publish(1, twist_bytes(0.05))
        client.receive(
            lambda: any("another console (page client" in s["message"] for s in client.statuses[before:]),
            10,
            "the status saying the page commands",
        )
        page_until_published(0.07)  # the page still commands
        assert not [m for m in consoles["twists"] if m.twist.angular.z in (0.05,)]
    finally:
        page.close()
        client.close()


def test_foxglove_numbers_beyond_a_double_are_refused_with_a_reason(consoles):
    from foxglove_client import FoxgloveClient

    client = FoxgloveClient(consoles["teleop_foxglove"])
    try:
        advertise(client, [1], encoding="json")
        before = len(client.statuses)
        client.publish(1, b'{"linear": {"x": 1' + b"0" * 400 + b'}, "angular": {}}')
        client.receive(lambda: len(client.statuses) > before, 10, "the refusal")
        assert "too large" in client.statuses[before]["message"], client.statuses[before:]
        marked(consoles, client, 1, 0.06, encoding="json")  # served after it: the JSON channel publishes
    finally:
        client.close()
    assert "OverflowError" not in "".join(consoles["teleop"].lines)


def test_foxglove_is_view_only_by_default(consoles):
    """Without foxglove_teleop the server offers no client publishing, and an advertisement is refused."""
    from foxglove_client import FoxgloveClient

    client = FoxgloveClient(consoles["viewer_foxglove"])
    try:
        advertise(client, [1])
        assert "clientPublish" not in client.server_info["capabilities"]
        client.receive(lambda: client.statuses, 10, "the refusal of the advertisement")
        # the SDK's own refusal (the capability is not offered), or the bridge's if it asked
        messages = [s["message"].lower() for s in client.statuses]
        assert any("view-only" in m or "clientpublish" in m for m in messages), messages
    finally:
        client.close()
