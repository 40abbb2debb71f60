"""Who draws the frames: this thread, or render processes writing into shared memory.

:class:`LocalFrames` renders in the calling thread and leaves sky and overlay to the
encoder's thread; :class:`WorkerFrames` starts ``workers`` spawned processes, each with its
own OpenGL context, and hands their frames out in frame order. :func:`auto_workers` picks
the number.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import queue
import sys
import time
import traceback
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from heli_mj.processes import available_cores, die_with_parent

from .frames import FrameJob, Painter
from .gl import RenderError

if TYPE_CHECKING:
    from multiprocessing.connection import Connection

__all__ = ["LocalFrames", "WorkerFrames", "auto_workers"]

# Below this many frames per worker, starting a process (about 0.5 s) costs more than
# the worker saves.
_MIN_FRAMES_PER_WORKER = 90
_MAX_WORKERS = 4
_SLOTS = 3  # frames in flight per worker


class LocalFrames:
    """Frames rendered in this thread, finished (sky, overlay) in the encoder's thread.

    MuJoCo's render holds the GIL (a Python thread running beside it gets half its
    rate, as beside pure Python code), numpy and PIL mostly release it; so on two
    cores the calling thread renders and the encoder's thread does the rest. Frames
    go round a pool of buffers: :meth:`get` takes one, the encoder gives it back.
    """

    workers = 1

    def __init__(self, job: FrameJob, buffers: int = 6) -> None:
        self.painter = Painter(job)
        self.free: queue.Queue[np.ndarray] = queue.Queue()
        for _ in range(buffers):
            self.free.put(np.empty((job.height, job.width, 3), np.uint8))

    def get(self, k: int) -> np.ndarray:
        out = self.free.get()
        self.painter.render(k, out)
        return out

    def finish(self, k: int, rgb: np.ndarray) -> None:
        self.painter.finish(k, rgb)

    def release(self, rgb: np.ndarray) -> None:
        self.free.put(rgb)

    def close(self) -> None:
        self.painter.close()


def _worker_main(
    job: FrameJob,
    index: int,
    count: int,
    shared: ctypes.Array[ctypes.c_uint8],
    conn: Connection,
    llvmpipe_threads: int,
    worker_init: Callable[[], None] | None = None,
) -> None:
    """A rendering process: draws frames ``index, index + count, ...`` into its slots.

    Flow control: it may fill ``_SLOTS`` slots before the parent has read any; each
    ``"free"`` from the parent returns one. ``"stop"``, a closed pipe or its last frame
    ends it (the slots are the parent's memory and stay readable).
    Ctrl-C goes to the whole process group; the parent decides (``stop_requested``):
    the CLI passes a ``worker_init`` that leaves SIGINT and SIGTERM to it.
    """
    die_with_parent()
    if worker_init is not None:
        worker_init()
    # Mesa's llvmpipe starts one raster thread per core in every context; with one
    # process per core that is oversubscription. Read when the first context is made.
    os.environ.setdefault("LP_NUM_THREADS", str(llvmpipe_threads))
    painter = None
    try:
        slots = np.frombuffer(memoryview(shared), dtype=np.uint8).reshape(
            count, _SLOTS, job.height, job.width, 3
        )[index]
        painter = Painter(job)
        credits = _SLOTS
        for j, k in enumerate(range(index, job.frames, count)):
            while credits == 0 or conn.poll():
                message = conn.recv()
                if message == "stop":
                    return
                credits += 1
            painter.paint(k, slots[j % _SLOTS])
            credits -= 1
            conn.send(("frame", k))
    except (EOFError, BrokenPipeError, KeyboardInterrupt):
        return
    except RenderError as exc:
        with contextlib.suppress(OSError):
            conn.send(("gl", str(exc)))
    except BaseException as exc:  # noqa: BLE001 - reported to the parent, which raises
        with contextlib.suppress(OSError):
            conn.send(("error", f"{type(exc).__name__}: {exc}", traceback.format_exc()))
    finally:
        if painter is not None:
            painter.close()
        conn.close()


class WorkerFrames:
    """Frames drawn by ``workers`` processes, handed out in frame order.

    Worker ``w`` draws frames ``w, w + workers, ...`` into its own ring of shared
    memory slots; :meth:`get` waits for frame ``k`` in its worker's slot, and
    :meth:`release` gives the slot back.
    """

    def __init__(
        self, job: FrameJob, workers: int, worker_init: Callable[[], None] | None = None
    ) -> None:
        ctx = multiprocessing.get_context("spawn")
        self.workers = workers
        self.shared = ctx.RawArray(ctypes.c_uint8, workers * _SLOTS * job.height * job.width * 3)
        self.slots = np.frombuffer(memoryview(self.shared), dtype=np.uint8).reshape(
            workers, _SLOTS, job.height, job.width, 3
        )
        cores = available_cores()
        threads = cores // workers if cores // workers > 1 else 0
        self.conns: list[Connection] = []
        self.procs: list[multiprocessing.process.BaseProcess] = []
        try:
            with _main_not_rerun():
                for w in range(workers):
                    parent, child = ctx.Pipe()
                    proc = ctx.Process(
                        target=_worker_main,
                        name=f"heli-mj-render-{w}",
                        args=(job, w, workers, self.shared, child, threads, worker_init),
                        daemon=True,
                    )
                    proc.start()
                    child.close()
                    self.conns.append(parent)
                    self.procs.append(proc)
        except BaseException:
            self.close()
            raise

    def get(self, k: int) -> np.ndarray:
        w = k % self.workers
        conn, proc = self.conns[w], self.procs[w]
        while not conn.poll(0.2):
            if not proc.is_alive() and not conn.poll():
                raise RuntimeError(f"render worker {w} exited with code {proc.exitcode}")
        try:
            message = conn.recv()
        except EOFError:
            raise RuntimeError(f"render worker {w} exited with code {proc.exitcode}") from None
        if message[0] == "gl":
            raise RenderError(message[1])
        if message[0] == "error":
            raise RuntimeError(f"render worker {w}: {message[1]}\n{message[2]}")
        if message != ("frame", k):
            raise RuntimeError(f"render worker {w} sent {message!r}, expected frame {k}")
        return self.slots[w, (k // self.workers) % _SLOTS]

    def release(self, k: int) -> None:
        with contextlib.suppress(OSError):
            self.conns[k % self.workers].send("free")

    def close(self) -> None:
        for conn in self.conns:
            with contextlib.suppress(OSError):
                conn.send("stop")
        deadline = time.monotonic() + 5.0
        for proc in self.procs:
            proc.join(max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                proc.kill()
                proc.join()
        for conn in self.conns:
            conn.close()
        self.conns, self.procs = [], []


@contextlib.contextmanager
def _main_not_rerun() -> Iterator[None]:
    """Start spawned workers without running the ``__main__`` module again in each.

    ``spawn`` re-imports the parent's main script (or ``-m`` module) in every child so
    that objects defined there can be unpickled. A render worker needs nothing of it
    (its target and job live in this package), and for the ``heli-mj`` script it would
    import the whole CLI, numba included: 0.7 s of CPU per worker. Hiding the main
    module's file and spec while the processes start leaves the child's
    ``__mp_main__`` empty.
    """
    main = sys.modules.get("__main__")
    if main is None:
        yield
        return
    saved: dict[str, Any] = {
        name: main.__dict__[name] for name in ("__file__", "__spec__") if name in main.__dict__
    }
    try:
        main.__dict__.pop("__file__", None)
        if "__spec__" in saved:
            main.__spec__ = None
        yield
    finally:
        main.__dict__.update(saved)


def auto_workers(frames: int) -> int:
    """Rendering processes for ``frames`` frames: one per core but the encoder's, up to 4,
    each with at least 90 frames; 1 (render in this process) on up to two cores.

    On two cores, rendering here and encoding in a thread keeps both busy; two render
    processes add their start-up and, on a shared machine, stall each other (20 s of
    video, measured: best 3.6 s with one, 4.4 s with two; medians alike at 5 s; on a
    machine loaded by other work 13 s and 22 s).
    """
    if multiprocessing.current_process().daemon:
        return 1  # a daemonic process may not start children
    cores = available_cores()
    if cores <= 2:
        return 1
    return max(1, min(cores - 1, _MAX_WORKERS, frames // _MIN_FRAMES_PER_WORKER))
