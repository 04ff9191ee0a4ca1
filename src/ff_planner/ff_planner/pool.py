"""Worker processes that never import the caller's ``__main__`` (issue 18, section 6).

A planner is called from a ROS node, a script with top-level code (no ``if __name__ == "__main__":``),
``python - <<EOF``, ``python -c`` and a notebook. multiprocessing's spawn and forkserver start methods
re-import the parent's ``__main__`` in every worker (by path, or by module name): a script's top-level
code runs again in each worker (and starts pools of its own), a heredoc's ``<stdin>`` is looked for as
a file, and every worker start fails. Hiding ``__main__``'s ``__file__``/``__spec__`` while the pool
starts would race with the pool's own restarts of dead workers; overriding multiprocessing's private
``Popen._launch`` would break with Python's next minor version. So each worker is a plain child
process, ``python -c "...; ff_planner.pool.serve()"`` (``-c``, not ``-m``: a module run as ``-m`` is
imported a second time by the tasks that name it, and would hold two copies of the worker's state),
which imports nothing of the caller's, and talks to its pool over two pipes: length-prefixed pickles,
one task at a time (a task is a top-level function and its arguments, as for multiprocessing.Pool).

- BLAS single-threaded: the workers' environment pins ``OPENBLAS_NUM_THREADS=OMP_NUM_THREADS=1`` before
  numpy loads (a threaded OpenBLAS reduces in a scheduling-dependent order).
- Cancellation: :data:`CANCEL_SLOTS` flags in an anonymous shared memory file (``memfd``) that every
  worker maps; a task polls :func:`flag` (no thread in the worker: it runs tasks in its main thread).
- Ctrl-C in a terminal signals the whole process group: workers ignore SIGINT from their first line and
  are stopped by their owner (:meth:`WorkerPool.close`). A worker that dies is replaced; the task it was
  running fails with :class:`WorkerDied`. A worker whose owner dies reads end-of-file and exits.
- The workers' ``sys.path`` is the owner's (``PYTHONPATH``), so a task may name a function of any module
  the owner imports — but not of its ``__main__``, which the workers do not have: :meth:`WorkerPool.submit`
  refuses such a function at once, saying to move it into a module.

>>> chunks(list(range(5)), 2)
[[0, 1], [2, 3], [4]]
"""

from __future__ import annotations

import concurrent.futures
import importlib
import math
import mmap
import os
import pickle
import queue
import select
import struct
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable

from ff_kinematics.fast_linalg import SINGLE_THREAD_BLAS

CANCEL_SLOTS = 64
"""Cancellation flags shared by the owner and its workers, one per concurrent optimisation."""
STARTUP_TIMEOUT = 120.0
"""Seconds the workers may take to start (import numpy, scipy, Pinocchio) on a loaded machine."""
_SERVE = "import signal; signal.signal(signal.SIGINT, signal.SIG_IGN); import ff_planner.pool; ff_planner.pool.serve()"
_HEADER = struct.Struct("<Q")

_flags: mmap.mmap | None = None


class WorkerDied(RuntimeError):
    """A worker process exited while running a task (it is replaced)."""


class PoolClosed(RuntimeError):
    """The pool was closed before the task finished."""


class RemoteTraceback(Exception):
    """A worker's traceback, the ``__cause__`` of an exception a task raised there."""


def flag(slot: int) -> bool:
    """In a worker: whether the owner raised cancellation flag ``slot``."""
    return bool(_flags[slot])


def chunks(items: list, size: int) -> list[list]:
    """``items`` in consecutive pieces of ``size`` (the last one shorter)."""
    return [items[i : i + size] for i in range(0, len(items), size)]


def _check_importable(function: Callable) -> None:
    """ValueError unless a worker can import ``function`` (it cannot import the owner's ``__main__``)."""
    if getattr(function, "__module__", None) == "__main__":
        raise ValueError(
            f"{getattr(function, '__qualname__', function)} is defined in __main__, which planner workers do "
            "not import: define it in a module of your own and import it from there"
        )


def _call_each(function: Callable, argument_tuples: list[tuple]) -> list:
    return [function(*arguments) for arguments in argument_tuples]


def _write(stream, data: bytes) -> None:
    stream.write(_HEADER.pack(len(data)) + data)
    stream.flush()


def _read(stream) -> bytes:
    header = stream.read(_HEADER.size)
    if len(header) < _HEADER.size:
        raise EOFError
    data = stream.read(_HEADER.unpack(header)[0])
    if len(data) < _HEADER.unpack(header)[0]:
        raise EOFError
    return data


def serve() -> None:
    """A worker's main loop (``sys.argv``: task pipe, result pipe, flags file, modules to import before
    it reports ready): run tasks until end-of-file."""
    global _flags
    tasks_fd, results_fd, flags_fd = (int(arg) for arg in sys.argv[1:4])
    _flags = mmap.mmap(flags_fd, CANCEL_SLOTS)
    for module in sys.argv[4:]:
        importlib.import_module(module)
    with os.fdopen(tasks_fd, "rb") as tasks, os.fdopen(results_fd, "wb") as results:
        _write(results, pickle.dumps(os.getpid()))  # ready
        while True:
            try:
                frame = _read(tasks)
            except EOFError:
                return
            try:
                function, arguments = pickle.loads(frame)
                reply = (True, function(*arguments), "")
            except BaseException as error:
                reply = (False, error, traceback.format_exc())
            try:
                data = pickle.dumps(reply, pickle.HIGHEST_PROTOCOL)
            except Exception as error:
                data = pickle.dumps((False, RuntimeError(f"task result not picklable: {error}"), ""))
            try:
                _write(results, data)
            except BrokenPipeError:  # the owner is gone
                return


class _Worker:
    """One worker process and its two pipes (owner side)."""

    def __init__(self, flags_fd: int, environment: dict[str, str], preload: tuple[str, ...]):
        task_read, self._task_write = os.pipe()
        self._result_read, result_write = os.pipe()
        try:
            self.process = subprocess.Popen(
                [sys.executable, "-c", _SERVE, str(task_read), str(result_write), str(flags_fd), *preload],
                pass_fds=(task_read, result_write, flags_fd),
                env=environment,
                stdin=subprocess.DEVNULL,
            )
        finally:
            os.close(task_read)
            os.close(result_write)
        self.tasks = os.fdopen(self._task_write, "wb")
        self.results = os.fdopen(self._result_read, "rb")

    @property
    def pid(self) -> int:
        return self.process.pid

    def wait_ready(self, deadline: float) -> None:
        """Block until the worker has started, or RuntimeError (it exited, or the deadline passed)."""
        readable, _, _ = select.select([self._result_read], [], [], max(0.0, deadline - time.monotonic()))
        if not readable:
            raise RuntimeError(f"planner worker {self.pid} not up within {STARTUP_TIMEOUT} s")
        try:
            pickle.loads(_read(self.results))
        except EOFError:
            code = self.process.wait()
            raise RuntimeError(
                f"planner worker {self.pid} exited with code {code} while starting (its error is above)"
            ) from None

    def run(self, payload: bytes):
        """Send one task, return (ok, value, traceback text); EOFError/OSError if the worker died."""
        _write(self.tasks, payload)
        return pickle.loads(_read(self.results))

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
        self.process.wait()
        for stream in (self.tasks, self.results):
            try:
                stream.close()
            except OSError:  # a broken task pipe's buffered bytes
                pass


class WorkerPool:
    """``workers`` worker processes running tasks from one queue; thread-safe. Each imports the modules
    ``preload`` names before it counts as started."""

    def __init__(self, workers: int, preload: tuple[str, ...] = ()):
        self.workers = workers
        self._preload = tuple(preload)
        self._flags_fd = os.memfd_create("ff_planner_flags")
        os.ftruncate(self._flags_fd, CANCEL_SLOTS)
        self._flags = mmap.mmap(self._flags_fd, CANCEL_SLOTS)
        self._environment = dict(os.environ, **SINGLE_THREAD_BLAS)
        self._environment["PYTHONPATH"] = os.pathsep.join(path or os.getcwd() for path in sys.path)
        self._queue: queue.Queue = queue.Queue()
        self._closed = False
        self._lock = threading.Lock()
        self._workers: list[_Worker] = []
        try:
            self._workers = [
                _Worker(self._flags_fd, self._environment, self._preload) for _ in range(workers)
            ]
            deadline = time.monotonic() + STARTUP_TIMEOUT
            for worker in self._workers:
                worker.wait_ready(deadline)
        except BaseException:
            for worker in self._workers:
                worker.stop()
            self._flags.close()
            os.close(self._flags_fd)
            raise
        self._threads = [
            threading.Thread(
                target=self._dispatch, args=(index,), daemon=True, name=f"ff_planner worker {index}"
            )
            for index in range(workers)
        ]
        for thread in self._threads:
            thread.start()

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def pids(self) -> list[int]:
        return [worker.pid for worker in self._workers]

    def set_flag(self, slot: int, value: bool) -> None:
        """Raise or lower cancellation flag ``slot`` (the workers see it at their next :func:`flag`); once
        closed, nothing."""
        with self._lock:
            if not self._closed:
                self._flags[slot] = 1 if value else 0

    def submit(self, function: Callable, *args) -> concurrent.futures.Future:
        """``function(*args)`` in a worker, as a future. ValueError at once for a function of ``__main__``
        (the workers do not import it) or arguments that cannot be pickled."""
        _check_importable(function)
        payload = pickle.dumps((function, args), pickle.HIGHEST_PROTOCOL)
        future: concurrent.futures.Future = concurrent.futures.Future()
        with self._lock:
            if self._closed:
                raise PoolClosed("the planner's workers are closed")
            self._queue.put((future, payload))
        return future

    def starmap(
        self, function: Callable, argument_tuples: Iterable[tuple]
    ) -> list[concurrent.futures.Future]:
        """``function(*a)`` for each of ``argument_tuples`` in the workers, in chunks as Pool.starmap
        makes them (four per worker): the chunks' futures, each of a list of results."""
        _check_importable(function)
        arguments = [tuple(a) for a in argument_tuples]
        size = max(1, math.ceil(len(arguments) / (4 * self.workers)))
        return [self.submit(_call_each, function, chunk) for chunk in chunks(arguments, size)]

    def close(self) -> None:
        """Terminate the workers; unfinished tasks fail with :class:`PoolClosed`."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        for _ in self._threads:
            self._queue.put(None)
        for worker in list(self._workers):
            if worker.process.poll() is None:
                worker.process.terminate()
        for thread in self._threads:
            thread.join()
        for worker in self._workers:
            worker.stop()
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                break
            if item is not None and item[0].set_running_or_notify_cancel():
                item[0].set_exception(PoolClosed("the planner's workers were closed"))
        self._flags.close()
        os.close(self._flags_fd)

    def _dispatch(self, index: int) -> None:
        """One worker's thread: its tasks in turn, a replacement when it dies."""
        while True:
            item = self._queue.get()
            if item is None or self._closed:
                if item is not None and item[0].set_running_or_notify_cancel():
                    item[0].set_exception(PoolClosed("the planner's workers were closed"))
                return
            future, payload = item
            if not future.set_running_or_notify_cancel():
                continue
            worker = self._workers[index]
            try:
                ok, value, remote = worker.run(payload)
            except (EOFError, OSError):
                if self._closed:
                    future.set_exception(PoolClosed("the planner's workers were closed"))
                    return
                code = worker.process.wait()
                future.set_exception(
                    WorkerDied(f"planner worker {worker.pid} exited with code {code} in a task")
                )
                self._replace(index)
                continue
            except Exception as error:
                future.set_exception(RuntimeError(f"task result could not be read: {error}"))
                continue
            if ok:
                future.set_result(value)
            else:
                if remote:
                    value.__cause__ = RemoteTraceback(remote)
                future.set_exception(value)

    def _replace(self, index: int) -> None:
        self._workers[index].stop()
        try:
            worker = _Worker(self._flags_fd, self._environment, self._preload)
            worker.wait_ready(time.monotonic() + STARTUP_TIMEOUT)
        except (OSError, RuntimeError) as error:
            print(f"ff_planner: could not replace a planner worker: {error}", file=sys.stderr)
            return
        self._workers[index] = worker
