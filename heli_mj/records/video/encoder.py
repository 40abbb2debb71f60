"""H.264 into the mp4, and the frames handed to ``on_frame``, in a thread of their own."""

from __future__ import annotations

import contextlib
import io
import queue
import threading
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path

import av
import av.bitstream
import numpy as np

__all__ = ["Encoder", "FrameCallback"]

FrameCallback = Callable[[float, bytes], None]

_Item = tuple[
    int,
    float,
    av.VideoFrame | np.ndarray,
    Callable[[np.ndarray], None] | None,
    Callable[[], None] | None,
]
"""A queued frame: index, simulation time, frame, ``finish(rgb)``, ``done()``."""

# AVCC packets (4-byte lengths) -> Annex B with SPS/PPS before every IDR, then no SEI
# (x264 writes its version string as an SEI in front of the first frame).
_ANNEXB = "h264_mp4toannexb,filter_units=remove_types=6"


class Encoder:
    """H.264 encoding and muxing into an mp4, and the ``on_frame`` calls, in a thread.

    The calling thread renders (or collects frames from the workers) and hands over
    ``av.VideoFrame`` copies; this thread converts them to ``yuv420p``, encodes
    (x264 runs its own threads as well), muxes and calls ``on_frame`` in frame order.

    libx264 runs with ``annexb=0``: its packets are AVCC (what the mp4 muxer stores),
    and the mp4's ``avcC`` holds SPS/PPS once. For ``on_frame`` a copy of each packet
    goes through FFmpeg's bitstream filters (:data:`_ANNEXB`), made after the first
    ``mux`` because ``h264_mp4toannexb`` reads SPS/PPS from the stream's ``avcC``,
    which exists once the mp4 header is written.
    """

    def __init__(
        self,
        path: Path,
        fps: float,
        width: int,
        height: int,
        *,
        crf: int,
        preset: str,
        t0: float,
        on_frame: FrameCallback | None,
        frame_format: str,
        jpeg_quality: int,
    ) -> None:
        self.rate = Fraction(fps).limit_denominator(1001)
        self.container = av.open(str(path), mode="w", format="mp4")
        self.stream = self.container.add_stream("libx264", rate=self.rate)
        self.stream.width, self.stream.height, self.stream.pix_fmt = width, height, "yuv420p"
        self.stream.options = {
            "crf": str(crf),
            "preset": preset,
            "x264-params": f"bframes=0:keyint={max(1, round(fps))}:annexb=0",
        }
        # Frame threads: encode() hands a frame over and returns, where slice threads
        # (PyAV's default) would encode it before returning. A fixed number of them,
        # not one per core: x264's output depends on it, and so the same run gives the
        # same bytes on any machine (two keep up with four render workers).
        self.stream.codec_context.thread_type = "FRAME"
        self.stream.codec_context.thread_count = 2
        self.t0, self.on_frame, self.frame_format = t0, on_frame, frame_format
        self.jpeg_quality = jpeg_quality
        self.h264 = on_frame is not None and frame_format == "h264"
        self.bsf: av.bitstream.BitStreamFilterContext | None = None
        self.queue: queue.Queue[_Item | None] = queue.Queue(maxsize=3)
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, name="heli-mj-video", daemon=True)
        self.thread.start()

    def put(
        self,
        k: int,
        t: float,
        frame: av.VideoFrame | np.ndarray,
        finish: Callable[[np.ndarray], None] | None = None,
        done: Callable[[], None] | None = None,
    ) -> None:
        """Queue frame ``k`` (simulation time ``t``); re-raises an error of the thread.

        ``frame`` is an ``av.VideoFrame``, or an RGB array that this thread completes
        with ``finish(rgb)`` and copies; ``done()`` is called once it is no longer
        needed (also if the frame is dropped).
        """
        if self.error is not None:
            if done is not None:
                done()
            raise self.error
        self.queue.put((k, t, frame, finish, done))

    def finish(self) -> None:
        """Flush the encoder and the filters, close the file, re-raise a thread error."""
        self.queue.put(None)
        self.thread.join()
        if self.error is not None:
            raise self.error

    def abort(self) -> None:
        """Stop the thread without flushing and close the file (removed by the caller)."""
        if self.thread.is_alive():
            self.error = self.error or _Aborted()
            with contextlib.suppress(queue.Empty):
                while True:  # make room, then wake the thread up
                    item = self.queue.get_nowait()
                    if item is not None and item[4] is not None:
                        item[4]()
            self.queue.put(None)
            self.thread.join()
        with contextlib.suppress(Exception):
            self.container.close()

    def _run(self) -> None:
        ended = False  # the end marker was taken off the queue: drain no further
        try:
            while True:
                item = self.queue.get()
                if item is None:
                    ended = True
                    break
                k, t, frame, finish, done = item
                try:
                    if self.error is not None:
                        continue
                    if isinstance(frame, np.ndarray):
                        if finish is not None:
                            finish(frame)
                        frame = av.VideoFrame.from_ndarray(frame, format="rgb24")  # a copy
                finally:
                    if done is not None:
                        done()
                frame.pts = k
                frame.time_base = 1 / self.rate
                if self.on_frame is not None and self.frame_format == "jpeg":
                    buf = io.BytesIO()
                    frame.to_image().save(buf, format="JPEG", quality=self.jpeg_quality)
                    self.on_frame(t, buf.getvalue())
                self._mux(self.stream.encode(frame))
            if self.error is None:
                self._mux(self.stream.encode(None))
                if self.bsf is not None:
                    self._emit(self.bsf.filter(None))
                self.container.close()
        except BaseException as exc:  # noqa: BLE001 - handed to the calling thread
            self.error = exc
            # drain up to the end marker so the producer never blocks; a failure after it
            # (flushing the encoder, closing the file on a full disk) waits for no other
            while not ended and (item := self.queue.get()) is not None:
                if item[4] is not None:
                    item[4]()

    def _mux(self, packets: list[av.Packet]) -> None:
        for packet in packets:
            copy_ = None
            if self.h264:
                copy_ = av.Packet(bytes(packet))  # mux() takes the packet's data
                copy_.pts, copy_.dts = packet.pts, packet.dts
                copy_.time_base, copy_.is_keyframe = packet.time_base, packet.is_keyframe
            self.container.mux(packet)
            if copy_ is not None:
                if self.bsf is None:
                    self.bsf = av.bitstream.BitStreamFilterContext(_ANNEXB, self.stream)
                self._emit(self.bsf.filter(copy_))

    def _emit(self, units: list[av.Packet]) -> None:
        assert self.on_frame is not None
        for unit in units:
            if unit.pts is None or unit.time_base is None:
                raise RuntimeError("the H.264 bitstream filter gave a unit without a time")
            self.on_frame(self.t0 + float(unit.pts * unit.time_base), bytes(unit))


class _Aborted(Exception):
    """The render stopped before the last frame; the encoder thread drops the rest."""
