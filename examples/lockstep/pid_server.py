"""A controller in its own process, in lockstep with heli-mj over TCP (reference client).

    python examples/lockstep/pid_server.py [PORT] [--slow S] [--garbage-at T] [--drop-at T]
    heli-mj run --controller tcp://127.0.0.1:PORT

It listens on 127.0.0.1:PORT (0 or none: a free port), prints ``listening on PORT``
and serves every connection (one per heli-mj run, several at once for a study) with
the law of ``examples/fmu/pid_law.h``, speaking the wire format of
``heli_mj/loop/lockstep.py`` (docs/controllers.md). It needs nothing but the standard
library, so it is also the template for a port to another language: pid_server.c is
the same in C. ``--slow``, ``--garbage-at`` and ``--drop-at`` make it misbehave, for
the tests: sleep S seconds before every reply, send 24 bytes of text instead of a reply
from time T on, close the connection at time T.
"""

from __future__ import annotations

import argparse
import socket
import socketserver
import struct
import sys
import time

REQUEST = struct.Struct("<14d")  # kind, t, y[6], r[6]
REPLY = struct.Struct("<3d")  # kind, a, b
HELLO, STEP, BYE = 1.0, 2.0, 3.0
GAINS = {"K_eps": 40.0, "K_p": 10.0, "K_deps": 15.0, "K_dp": 2.0, "K_i": 20.0, "u_trim": 0.0}


def read_exactly(sock: socket.socket, n: int) -> bytes | None:
    buf = b""
    while len(buf) < n:
        chunk = sock.recv(n - len(buf))
        if not chunk:
            return None
        buf += chunk
    return buf


class Handler(socketserver.BaseRequestHandler):
    options: argparse.Namespace

    def handle(self) -> None:
        sock = self.request
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        opt = self.options
        g = GAINS
        Ts, z = 0.0, 0.0
        while True:
            data = read_exactly(sock, REQUEST.size)
            if data is None:
                return
            kind, t, *rest = REQUEST.unpack(data)
            y, r = rest[:6], rest[6:]
            if kind == BYE:
                return
            if kind == HELLO:
                Ts, z = t, 0.0
                sock.sendall(REPLY.pack(HELLO, 1.0, 0.0))
                continue
            if opt.drop_at is not None and t >= opt.drop_at:
                return
            if opt.garbage_at is not None and t >= opt.garbage_at:
                sock.sendall(b"not a reply, just text!\n")
                continue
            if opt.slow:
                time.sleep(opt.slow)
            e_eps, e_p = y[0] - r[0], y[1] - r[1]
            e_deps, e_dp = y[2] - r[2], y[3] - r[3]
            common = g["u_trim"] - g["K_eps"] * e_eps - g["K_deps"] * e_deps - g["K_i"] * z
            diff = -g["K_p"] * e_p - g["K_dp"] * e_dp
            z = z + Ts * e_eps
            sock.sendall(REPLY.pack(STEP, common + diff, common - diff))


class Server(socketserver.ThreadingTCPServer):
    allow_reuse_address = True
    daemon_threads = True


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("port", type=int, nargs="?", default=0)
    p.add_argument("--slow", type=float, default=0.0)
    p.add_argument("--garbage-at", type=float, default=None)
    p.add_argument("--drop-at", type=float, default=None)
    opt = p.parse_args(argv)
    Handler.options = opt
    with Server(("127.0.0.1", opt.port), Handler) as server:
        print(f"listening on {server.server_address[1]}", flush=True)
        try:
            server.serve_forever()
        except KeyboardInterrupt:
            pass
    sys.exit(0)


if __name__ == "__main__":
    main()
