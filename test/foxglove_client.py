"""A Foxglove WebSocket protocol client for the tests and benchmarks (the console's Foxglove server)."""

import json
import time

from websockets.sync.client import connect


class FoxgloveClient:
    """A Foxglove WebSocket protocol client (spec: foxglove/ws-protocol docs/spec.md) over `websockets`.

    foxglove-sdk servers speak it as subprotocol ``foxglove.sdk.v1``, the same protocol as
    ``foxglove.websocket.v1`` under a new name (Foxglove; Lichtblick since lichtblick-suite/lichtblick#819)."""

    def __init__(self, port: int):
        self.socket = connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], open_timeout=10)
        self.server_info: dict | None = None
        self.channels: dict[str, dict] = {}
        self.statuses: list[dict] = []
        self.data: list[tuple[int, bytes]] = []

    def receive(self, until, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not until():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise AssertionError(f"Foxglove client: timed out after {timeout} s waiting for {what}")
            try:
                frame = self.socket.recv(timeout=remaining)
            except TimeoutError:
                continue
            if isinstance(frame, bytes):
                assert frame[0] == 0x01  # message data: subscription id, receive time, payload
                self.data.append((int.from_bytes(frame[1:5], "little"), frame[13:]))
                continue
            message = json.loads(frame)
            if message["op"] == "serverInfo":
                self.server_info = message
            elif message["op"] == "advertise":
                self.channels.update({c["topic"]: c for c in message["channels"]})
            elif message["op"] == "status":
                self.statuses.append(message)

    def send_json(self, message: dict) -> None:
        self.socket.send(json.dumps(message))

    def publish(self, channel_id: int, payload: bytes) -> None:
        self.socket.send(b"\x01" + channel_id.to_bytes(4, "little") + payload)

    def close(self) -> None:
        self.socket.close()
