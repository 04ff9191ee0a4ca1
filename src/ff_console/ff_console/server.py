"""The console's HTTP and WebSocket server (ROS-free): serves the page, streams the scene, takes commands.

One port serves both: ``GET /`` and the page's files (every script, style and module is served from
``web_root``: no CDN), and ``/ws``, the WebSocket that streams JSON to the page and takes its commands.
The server runs its own asyncio loop in a thread; the node hands it state with :meth:`ConsoleServer.update`
(any thread) and gets validated commands through ``on_command(client_id, message)``.

Security: it binds where it is told (the node allows only loopback unless exposed, and exposing needs a
token); with a token, ``/ws`` needs ``?token=<token>``. Every request, the page's files as well as the
WebSocket, must name this console in its ``Host`` header (one of :func:`allowed_hosts` with the console's
port: a DNS-rebinding page reaches 127.0.0.1 under its own name, so its requests name another host) and,
if it has an ``Origin``, come from exactly ``http://<allowed host>:<port>`` (a page elsewhere cannot read
the page or drive the arm through the operator's browser); a duplicated ``Host`` or ``Origin`` is a 400,
a path longer than :data:`MAX_PATH_BYTES` a 414. Frames are at most :data:`MAX_FRAME_BYTES`, commands are
validated by :mod:`ff_console.protocol` and rate-limited per connection, and one console at a time, page
or Foxglove client, commands motion (:class:`ff_console.protocol.MotionControl`, shared with the
Foxglove bridge).
"""

from __future__ import annotations

import asyncio
import hmac
import http
import itertools
import json
import logging
import mimetypes
import socket
import threading
import urllib.parse
from collections.abc import Callable, Iterable
from pathlib import Path

from websockets.asyncio.server import ServerConnection, serve
from websockets.datastructures import Headers, MultipleValuesError
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from ff_console.protocol import Limits, MotionControl, RateLimit, Rejected, Twist, parse

MAX_FRAME_BYTES = 64 * 1024
"""Largest WebSocket frame the server reads (the protocol's own limit is far lower); larger closes."""
TWIST_RATE, TWIST_BURST = 100.0, 20
"""Twists per second per connection (the page sends 50 while an input is held)."""
COMMAND_RATE, COMMAND_BURST = 5.0, 10
"""Other commands (mode, pause, plan, reset) per second per connection."""
CONTROL_HOLD = 1.0
"""s after its last twist during which a console keeps motion control against another one."""
MAX_PATH_BYTES = 2048
"""Longest request path (the page's longest is about 40 bytes); longer gets 414."""
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
"""Addresses that serve only this machine; binding one of them, the page may be reached by any of them."""
WILDCARD_HOSTS = ("0.0.0.0", "::", "")
"""Addresses that bind every interface; the page is then reached by this machine's host name (or the
names given)."""
# Kinds of state the page gets; the latest of each is kept. "Event" kinds are sent to every client as
# they come and the last one again to a client that connects later; "stream" kinds at most at their rate.
EVENT_KINDS = ("hello", "regions", "plan_progress", "plan_result")
_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8", ".css": "text/css"}

log = logging.getLogger("ff_console.server")


class ConsoleServer:
    def __init__(
        self,
        web_root: Path,
        host: str,
        port: int,
        limits: Limits,
        on_command: Callable[[int, object], None],
        token: str = "",
        stream_rates: dict[str, float] | None = None,
        host_names: Iterable[str] = (),
        motion: MotionControl | None = None,
    ):
        self.web_root = Path(web_root)
        self.host, self.port, self.limits, self.token = host, port, limits, token
        self.hosts = allowed_hosts(host, host_names)
        self.motion = motion or MotionControl(CONTROL_HOLD, TWIST_RATE, TWIST_BURST)
        self.on_command = on_command
        self.stream_rates = stream_rates or {"scene": 50.0, "status": 20.0}
        self._latest: dict[str, str] = {}
        self._clients: dict[int, ServerConnection] = {}  # those that get the state
        self._commanders: dict[int, ServerConnection] = {}  # every connection (replies, rejections)
        self._ids = itertools.count(1)
        self._changed: dict[str, asyncio.Event] = {}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._started = threading.Event()
        self._stop: asyncio.Future | None = None
        self._error: BaseException | None = None
        self._tasks: set[asyncio.Task] = set()

    # ------------------------------------------------------------------------------- lifecycle
    def start(self) -> None:
        """Bind and serve in a thread; OSError (port in use, bad address) is raised here."""
        self._thread = threading.Thread(target=self._run, name="ff_console_server", daemon=True)
        self._thread.start()
        self._started.wait()
        if self._error is not None:
            raise self._error

    def stop(self) -> None:
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set_result, None)
        if self._thread is not None:
            self._thread.join(5.0)

    def _run(self) -> None:
        asyncio.run(self._main())

    async def _main(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._stop = self._loop.create_future()
        self._changed = {kind: asyncio.Event() for kind in self.stream_rates}
        try:
            server = await serve(
                self._connection,
                self.host,
                self.port,
                process_request=self._http,
                max_size=MAX_FRAME_BYTES,
                compression=None,
                server_header="ff_console",
                logger=log,
            )
        except OSError as error:
            self._error = error
            self._started.set()
            return
        self.port = server.sockets[0].getsockname()[1]
        self._started.set()
        streams = [asyncio.create_task(self._stream(kind, rate)) for kind, rate in self.stream_rates.items()]
        try:
            await self._stop
        finally:
            for task in streams:
                task.cancel()
            server.close()
            try:  # a half-open HTTP request would otherwise hold the shutdown for open_timeout
                await asyncio.wait_for(server.wait_closed(), 1.0)
            except TimeoutError:
                pass

    # ----------------------------------------------------------------------------- state out
    def update(self, kind: str, payload: dict) -> None:
        """Hand the page the latest ``kind`` (thread-safe). Event kinds go out at once, stream kinds at
        their rate; nothing is queued behind a slow client (it gets the latest when it is ready)."""
        text = json.dumps({"type": kind, **payload}, separators=(",", ":"), allow_nan=False)
        if self._loop is not None and not self._loop.is_closed():
            self._loop.call_soon_threadsafe(self._set_latest, kind, text)

    def send_to(self, client: int, kind: str, payload: dict) -> None:
        """One message to one client (thread-safe): replies and rejections."""
        text = json.dumps({"type": kind, **payload}, separators=(",", ":"), allow_nan=False)
        if self._loop is not None and not self._loop.is_closed():
            self._loop.call_soon_threadsafe(self._send_one, client, text)

    def _set_latest(self, kind: str, text: str) -> None:
        self._latest[kind] = text
        if kind in self._changed:
            self._changed[kind].set()
        else:
            for connection in list(self._clients.values()):
                self._spawn(self._send(connection, text))

    def _send_one(self, client: int, text: str) -> None:
        connection = self._commanders.get(client)
        if connection is not None:
            self._spawn(self._send(connection, text))

    def _spawn(self, coroutine) -> None:
        task = asyncio.get_running_loop().create_task(coroutine)
        self._tasks.add(task)  # the loop keeps only weak references to tasks
        task.add_done_callback(self._tasks.discard)

    @staticmethod
    async def _send(connection: ServerConnection, text: str) -> None:
        try:
            await connection.send(text)
        except ConnectionClosed:
            pass

    async def _stream(self, kind: str, rate: float) -> None:
        changed = self._changed[kind]
        while True:
            await changed.wait()
            changed.clear()
            text = self._latest[kind]
            await asyncio.gather(*(self._send(c, text) for c in list(self._clients.values())))
            await asyncio.sleep(1.0 / rate)

    # ------------------------------------------------------------------------------ HTTP, auth
    def _http(self, connection: ServerConnection, request: Request) -> Response | None:
        try:
            refusal = self._check_request(request)
            if refusal is not None:
                return refusal
            url = urllib.parse.urlsplit(request.path)
            if url.path == "/ws":
                return self._check_token(urllib.parse.parse_qs(url.query))
            if request.headers.get("Upgrade"):
                return _response(http.HTTPStatus.NOT_FOUND, b"WebSocket is at /ws\n")
            return self._static(url.path)
        except MultipleValuesError as error:
            return _response(http.HTTPStatus.BAD_REQUEST, f"header {error} given more than once\n".encode())

    def _check_request(self, request: Request) -> Response | None:
        """A refusal unless the request names this console (Host) and comes from its page (Origin)."""
        if len(request.path.encode()) > MAX_PATH_BYTES:
            return _response(
                http.HTTPStatus.REQUEST_URI_TOO_LONG, f"path longer than {MAX_PATH_BYTES} bytes\n".encode()
            )
        for name in ("Host", "Origin"):
            if len(request.headers.get_all(name)) > 1:
                return _response(
                    http.HTTPStatus.BAD_REQUEST, f"header {name} given more than once\n".encode()
                )
        host = request.headers.get("Host", "")
        if not self._names_this_console(host):
            return _response(
                http.HTTPStatus.MISDIRECTED_REQUEST,
                f"Host {host[:100]!r} is not this console (it answers to {', '.join(self.hosts)} on port "
                f"{self.port}; name more with --expose NAME,...)\n".encode(),
            )
        origin = request.headers.get("Origin")
        if origin is not None and not self._own_origin(origin):
            return _response(
                http.HTTPStatus.FORBIDDEN, f"origin {origin[:100]!r} is not this console's page\n".encode()
            )
        return None

    def _names_this_console(self, authority: str) -> bool:
        """Whether ``host[:port]`` is one of the allowed hosts with the console's port."""
        return _authority(authority) in {(name, self.port) for name in self.hosts}

    def _own_origin(self, origin: str) -> bool:
        """Whether ``origin`` is exactly ``http://<allowed host>[:<port>]`` (not https, no path)."""
        scheme, _, authority = origin.partition("://")
        return scheme == "http" and self._names_this_console(authority)

    def _check_token(self, query: dict) -> Response | None:
        if self.token and not hmac.compare_digest(query.get("token", [""])[0].encode(), self.token.encode()):
            return _response(
                http.HTTPStatus.UNAUTHORIZED, b"missing or wrong token: open the URL ff console printed\n"
            )
        return None

    def _static(self, path: str) -> Response:
        parts = [part for part in urllib.parse.unquote(path).split("/") if part] or ["index.html"]
        # Names are checked, not resolved: the installed files are symlinks (colcon --symlink-install).
        file = self.web_root.joinpath(*parts)
        try:
            found = not any(part.startswith(".") or "\\" in part for part in parts) and file.is_file()
            body = file.read_bytes() if found else b""
        except OSError:  # e.g. a name too long for the file system, or not readable
            found = False
        if not found:
            return _response(http.HTTPStatus.NOT_FOUND, f"no {path[:100]} here\n".encode())
        content_type = (
            _TYPES.get(file.suffix) or mimetypes.guess_type(file.name)[0] or "application/octet-stream"
        )
        headers = [
            ("Content-Type", content_type),
            ("Cache-Control", "no-cache"),
            ("X-Content-Type-Options", "nosniff"),
            (
                "Content-Security-Policy",
                "default-src 'self'; script-src 'self' 'unsafe-inline'; img-src 'self' data:; connect-src 'self'",
            ),
        ]
        headers.append(("Content-Length", str(len(body))))
        return Response(200, "OK", Headers(headers), body)

    # ------------------------------------------------------------------------------ commands in
    async def _connection(self, connection: ServerConnection) -> None:
        client = next(self._ids)
        twists, commands = RateLimit(TWIST_RATE, TWIST_BURST), RateLimit(COMMAND_RATE, COMMAND_BURST)
        # ?stream=0: a connection that only commands (the page's twist sender) gets no state
        streamed = urllib.parse.parse_qs(urllib.parse.urlsplit(connection.request.path).query).get(
            "stream"
        ) != ["0"]
        if streamed:
            self._clients[client] = connection
        self._commanders[client] = connection
        try:
            # the last events (hello, regions, plan); stream kinds only as they come, never a stale one
            for kind in EVENT_KINDS if streamed else ():
                if kind in self._latest:
                    await connection.send(self._latest[kind])
            async for frame in connection:
                try:
                    message = parse(frame, self.limits)
                    bucket = twists if isinstance(message, Twist) else commands
                    if not bucket.allow():
                        raise Rejected(f"{type(message).__name__}: more than the allowed rate; slow down")
                    if isinstance(message, Twist):
                        self.motion.take(f"page client {client}")
                    self.on_command(client, message)
                except Rejected as error:
                    await connection.send(json.dumps({"type": "rejected", "reason": str(error)}))
        except ConnectionClosed:
            pass
        finally:
            self._clients.pop(client, None)
            del self._commanders[client]
            self.motion.release(f"page client {client}")

    @property
    def client_count(self) -> int:
        return len(self._clients)


def allowed_hosts(host: str, names: Iterable[str] = ()) -> tuple[str, ...]:
    """The names the console answers to in a request's ``Host`` (and its page's ``Origin``), lowercase,
    IPv6 addresses without brackets: every loopback name if it binds loopback; else the bound address
    (a wildcard bind: this machine's host name), and ``names`` (``--expose NAME,...``) in either case.

    >>> allowed_hosts("127.0.0.1")
    ('127.0.0.1', 'localhost', '::1')
    >>> allowed_hosts("10.0.0.5", ["Console.lab", "[fd00::5]"])
    ('10.0.0.5', 'console.lab', 'fd00::5')
    """
    bound = (
        LOOPBACK_HOSTS
        if host in LOOPBACK_HOSTS
        else (socket.gethostname(),)
        if host in WILDCARD_HOSTS
        else (host,)
    )
    hosts = [name.strip().strip("[]").lower() for name in (*bound, *names)]
    return tuple(dict.fromkeys(name for name in hosts if name))


def _authority(text: str) -> tuple[str, int] | None:
    """(host, port) of ``host[:port]`` or ``[v6][:port]`` (port 80 if none), None if malformed.

    >>> _authority("[::1]:8080"), _authority("LocalHost"), _authority("evil:x")
    (('::1', 8080), ('localhost', 80), None)
    """
    host, port = text, "80"
    if text.startswith("["):
        host, _, rest = text[1:].partition("]")
        if rest:
            if not rest.startswith(":"):
                return None
            port = rest[1:]
    elif ":" in text:
        host, port = text.rsplit(":", 1)
    if not port.isdigit() or len(port) > 5 or not host or any(c in host for c in "/@?#[] "):
        return None
    return host.lower(), int(port)


def _response(status: http.HTTPStatus, body: bytes) -> Response:
    headers = Headers(
        [
            ("Content-Type", "text/plain; charset=utf-8"),
            ("X-Content-Type-Options", "nosniff"),  # refusals may quote the request's headers
            ("Content-Length", str(len(body))),
        ]
    )
    return Response(status.value, status.phrase, headers, body)
