"""A controller in another process, in lockstep with the loop over TCP.

``--controller tcp://HOST:PORT`` runs a controller that lives in another process (any
language: MATLAB, C/C++ on a target, a ROS node behind a bridge), as PX4's
software-in-the-loop does: every control period heli-mj sends the time, the
measurement and the reference and waits for the command before the plant moves on.
The controller is the server (it listens on ``HOST:PORT``); heli-mj connects once per
run, at ``reset()``. A plain TCP socket with fixed frames, so a client needs no
library (C: POSIX sockets; MATLAB: ``tcpserver``).

The wire format (``docs/controllers.md``, "A controller in another process"), every
number an IEEE-754 float64, little-endian:

=========  ====================================  ===================================
frame      heli-mj sends (14 numbers, 112 bytes)  the controller replies (3, 24 bytes)
=========  ====================================  ===================================
HELLO      ``[1, Ts, 0 x 12]``                     ``[1, 1 (protocol version), 0]``
STEP       ``[2, t, y[0..5], r[0..5]]``             ``[2, u_front, u_back]`` (V)
BYE        ``[3, t, 0 x 12]``                      nothing: heli-mj closes
=========  ====================================  ===================================

``y`` and ``r`` are the measurement and the reference of the public interface
(:mod:`heli_mj.loop.controller`: ``[eps, p, eps', p', lambda, lambda']``, rad, rad/s).
The first number of every reply echoes the frame's kind, so a peer that is not a
heli-mj controller is told apart from one that answers. A reply that does not come
within ``timeout`` seconds (``tcp://HOST:PORT?timeout=SECONDS``, default 10 s), a peer
that closes the connection, a wrong kind or protocol version end the run with the
reason (:class:`~heli_mj.loop.controller.ControllerError`); the periods before are
logged as for any failing controller. A non-finite command ends the run as diverged,
as for any controller.
"""

from __future__ import annotations

import math
import socket
import struct
import time
from typing import Any
from urllib.parse import parse_qs, urlsplit

import numpy as np

from heli_mj.loop.controller import ControllerError

PROTOCOL_VERSION = 1
HELLO, STEP, BYE = 1.0, 2.0, 3.0
REQUEST = struct.Struct("<14d")
REPLY = struct.Struct("<3d")
DEFAULT_TIMEOUT_S = 10.0
CONNECT_TIMEOUT_S = 5.0


def is_lockstep(spec: str) -> bool:
    """Whether ``spec`` names a lockstep controller (``tcp://HOST:PORT``)."""
    return spec.startswith("tcp://")


def parse_address(spec: str) -> tuple[str, int, float]:
    """``(host, port, timeout_s)`` of ``tcp://HOST:PORT[?timeout=S]``; one line if malformed."""
    parts = urlsplit(spec)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme != "tcp" or not parts.hostname or port is None or parts.path not in ("", "/"):
        raise ControllerError(
            f"controller {spec!r}: expected tcp://HOST:PORT (a lockstep controller listening there)"
        )
    query = parse_qs(parts.query, keep_blank_values=True)
    unknown = sorted(set(query) - {"timeout"})
    if unknown:
        raise ControllerError(f"controller {spec}: unknown option {unknown[0]!r} (only timeout)")
    timeout = DEFAULT_TIMEOUT_S
    if "timeout" in query:
        text = query["timeout"][-1]
        try:
            timeout = float(text)
        except ValueError:
            timeout = math.nan
        if not (math.isfinite(timeout) and 0.0 < timeout <= 3600.0):
            raise ControllerError(
                f"controller {spec}: timeout must be seconds in (0, 3600], got {text!r}"
            )
    return parts.hostname, port, timeout


class LockstepController:
    """A controller served by another process at ``tcp://HOST:PORT`` (module docstring)."""

    def __init__(self, spec: str, Ts: float) -> None:
        self.spec = self.name = spec
        self.host, self.port, self.timeout = parse_address(spec)
        self.Ts = float(Ts)
        self._sock: socket.socket | None = None
        self._out = bytearray(REQUEST.size)
        self._request = np.zeros(14)
        self.periods = 0
        self.wait_s = 0.0  # time spent waiting for replies (what the lockstep costs)

    def _fail(self, what: str) -> ControllerError:
        self.close(bye=False)
        return ControllerError(f"controller {self.spec}: {what}")

    def _exchange(self, kind: float, t: float) -> tuple[float, float, float]:
        sock = self._sock
        assert sock is not None
        self._request[0] = kind
        self._request[1] = t
        REQUEST.pack_into(self._out, 0, *self._request)
        t0 = time.perf_counter()
        try:
            sock.sendall(self._out)
            data = _recv_exactly(sock, REPLY.size)
        except TimeoutError:
            raise self._fail(
                f"no reply within {self.timeout:g} s at t = {t:.4f} s (too slow or stopped)"
            ) from None
        except OSError as exc:
            raise self._fail(
                f"connection lost at t = {t:.4f} s: {exc.strerror or type(exc).__name__}"
            ) from None
        self.wait_s += time.perf_counter() - t0
        if data is None:
            raise self._fail(f"the controller closed the connection at t = {t:.4f} s")
        echo, a, b = REPLY.unpack(data)
        if echo != kind:
            raise self._fail(
                f"reply at t = {t:.4f} s is not a heli-mj lockstep reply (its "
                f"first number is {echo!r}, expected {kind:g}: the wire format "
                "is in docs/controllers.md)"
            )
        return echo, a, b

    def reset(self) -> None:
        """Connect (a fresh connection per run) and say hello."""
        self.close()
        try:
            sock = socket.create_connection((self.host, self.port), timeout=CONNECT_TIMEOUT_S)
        except OSError as exc:
            raise ControllerError(
                f"controller {self.spec}: cannot connect: "
                f"{exc.strerror or type(exc).__name__} (is the controller "
                "listening?)"
            ) from None
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(self.timeout)
        self._sock = sock
        self._request[:] = 0.0
        _, version, _ = self._exchange(HELLO, self.Ts)
        if version != PROTOCOL_VERSION:
            raise self._fail(
                f"speaks protocol version {version!r}; heli-mj speaks {PROTOCOL_VERSION}"
            )
        self.periods = 0
        self.wait_s = 0.0

    def step(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        if self._sock is None:
            raise ControllerError(f"controller {self.spec}: step() before reset()")
        self._request[2:8] = y
        self._request[8:14] = r
        _, a, b = self._exchange(STEP, t)
        self.periods += 1
        return np.array((a, b))

    def close(self, bye: bool = True) -> None:
        """Say goodbye (best effort) and close the connection."""
        sock, self._sock = self._sock, None
        if sock is None:
            return
        if bye:
            try:
                sock.sendall(REQUEST.pack(BYE, 0.0, *([0.0] * 12)))
            except OSError:
                pass
        sock.close()

    def __del__(self) -> None:
        try:
            self.close(bye=False)
        except Exception:  # noqa: BLE001, S110 - interpreter shutdown
            pass


def _recv_exactly(sock: socket.socket, n: int) -> bytes | None:
    """``n`` bytes, or None when the peer closed first."""
    buf = bytearray()
    while len(buf) < n:
        chunk = sock.recv(n - len(buf))
        if not chunk:
            return None
        buf += chunk
    return bytes(buf)


def lockstep_identity(spec: str) -> dict[str, Any]:
    """What ``config.json`` records of a lockstep controller (its address only: the
    code behind it is not heli-mj's to see)."""
    host, port, timeout = parse_address(spec)
    return {
        "spec": spec,
        "kind": "lockstep",
        "host": host,
        "port": port,
        "timeout_s": timeout,
        "protocol_version": PROTOCOL_VERSION,
    }
