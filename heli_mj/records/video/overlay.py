"""The text drawn over each video frame: time, fault state, per motor the command.

:meth:`Overlay.lines` makes a frame's text where the trajectory is; :meth:`Overlay.draw`
writes it into the frame where it is rendered, from a cache of glyph cells.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

__all__ = ["MOTOR_COLOURS", "Line", "Overlay"]

_WHITE, _DIM, _ALERT = (235, 235, 235), (170, 178, 190), (255, 110, 80)
MOTOR_COLOURS = {"front": (120, 200, 255), "back": (255, 205, 90)}
"""Overlay colours of the two motors, those of the propeller discs in ``heli3dof.xml``."""

Line = list[tuple[str, tuple[int, int, int]]]


def _mono_font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    """A monospaced font (digits that do not jitter): matplotlib's DejaVu Sans Mono.

    Located without importing matplotlib; Pillow's default font if it is missing.
    """
    spec = importlib.util.find_spec("matplotlib")
    for root in (spec.submodule_search_locations or []) if spec else []:
        path = Path(root) / "mpl-data" / "fonts" / "ttf" / "DejaVuSansMono.ttf"
        if path.exists():
            return ImageFont.truetype(str(path), size)
    try:
        return ImageFont.load_default(size)
    except TypeError:  # Pillow < 10.1: fixed-size bitmap font
        return ImageFont.load_default()


def _degrees(rad: float) -> str:
    """An angle in degrees in a fixed width (7 characters)."""
    return f"{math.degrees(rad):+7.1f}" if math.isfinite(rad) else "    n/a"


def _volts(value: float) -> str:
    """``+7.2f`` without ``-0.00`` (a tiny negative value reads as a sign change)."""
    return f"{round(float(value), 2) + 0.0:+7.2f}"


class Overlay:
    """Time, fault state, and per motor the controller's command and the applied input.

    The text of every frame is made where the trajectory is (:meth:`lines`); drawing
    (:meth:`draw`) happens where the frame is rendered. Each line is a list of
    ``(text, colour)`` pieces.
    """

    def __init__(self, width: int, height: int, u_max: float) -> None:
        self.u_max = u_max
        self.size = max(10, round(height / 30))
        self.width = width
        self.font: _Glyphs | None = None  # made on the first draw (in the drawing process)

    def lines(
        self,
        t: float,
        u_ctrl: np.ndarray,
        u: np.ndarray,
        v: np.ndarray,
        fa: np.ndarray,
        x: np.ndarray | None = None,
        r: np.ndarray | None = None,
        *,
        faulty: tuple[bool, ...] | None = None,
    ) -> list[Line]:
        """A small table: time and fault state, then per motor ``u_ctrl``, ``fa``, ``u``.

        ``command`` is the controller's output, ``fault`` the actuator fault
        ``fa = v - u0`` and ``applied`` the input the motor gets, ``sat(u0 + fa)``;
        ``SAT`` marks a clipped input. With the fault compensated the command moves
        against the fault and the applied input stays where it was.
        """
        if faulty is None:  # no scenario: read the recorded fault
            active = bool(np.any(np.isfinite(fa) & (fa != 0.0)))
        else:  # the rule of heli_mj.records.fault_state: the scenario's components
            active = any(faulty)
        out: list[Line] = [
            [
                (f"t = {t:6.2f} s   ", _WHITE),
                ("fault active" if active else "no fault", _ALERT if active else _DIM),
            ],
            [("       command   fault  applied", _DIM)],
        ]
        for i, (name, colour) in enumerate(MOTOR_COLOURS.items()):
            clipped = bool(
                np.isfinite(u[i])
                and (
                    abs(u[i]) >= self.u_max - 1e-9
                    or (np.isfinite(v[i]) and abs(v[i] - u[i]) > 1e-9)
                )
            )
            fault = fa[i] if np.isfinite(fa[i]) else 0.0
            out.append(
                [
                    (f"{name:<5}", colour),
                    (f"  {_volts(u_ctrl[i])}", _WHITE),
                    (f" {_volts(fault)}", _ALERT if fault != 0.0 else _DIM),
                    (f"  {_volts(u[i])} V", _WHITE),
                    ("  SAT" if clipped else "     ", _ALERT),
                ]
            )  # same width: no jumping box
        if x is not None and r is not None:  # a tracking run: each axis against its reference
            out.append([("        elev   pitch  travel", _DIM)])
            out.append(
                [
                    ("ref  ", _DIM),
                    (f"{_degrees(r[0])} {_degrees(r[1])} {_degrees(r[4])} deg", _WHITE),
                ]
            )
            out.append(
                [
                    ("now  ", _DIM),
                    (f"{_degrees(x[0])} {_degrees(x[1])} {_degrees(x[4])} deg", _WHITE),
                ]
            )
        return out

    def draw(self, rgb: np.ndarray, lines: list[Line]) -> None:
        """Darken a box fitted to ``lines`` at the top left of ``rgb`` and write them."""
        if not lines:
            return
        if self.font is None:
            self.font = _Glyphs(_mono_font(self.size), self.size + 5)
        glyphs, pad = self.font, 8
        texts = ["".join(text for text, _ in line) for line in lines]
        w = min(rgb.shape[1], max(len(text) for text in texts) * glyphs.advance + 2 * pad)
        h = min(rgb.shape[0], len(lines) * glyphs.height + 10)
        alpha = np.zeros((h, w), np.uint16)
        colour = np.empty((h, w, 3), np.int16)
        colour[:] = _WHITE
        for i, (text, line) in enumerate(zip(texts, lines, strict=True)):
            y0 = 5 + i * glyphs.height
            y1 = min(h, y0 + glyphs.height)
            mask = glyphs.line(text)[: y1 - y0, : w - pad]
            alpha[y0:y1, pad : pad + mask.shape[1]] = mask
            x = pad
            for piece, piece_colour in line:
                colour[y0:y1, x : x + len(piece) * glyphs.advance] = piece_colour
                x += len(piece) * glyphs.advance
        box = rgb[:h, :w]
        dark = (box.astype(np.int16) * 102) >> 8  # 40 % of the picture behind the text
        box[:] = dark + (((colour - dark) * alpha[..., None]) >> 8)


class _Glyphs:
    """A monospaced font as a cache of glyph cells: a line of text is a row of cells.

    FreeType renders each character once; a line then costs a numpy gather instead of
    a rasterisation (drawing three lines per frame with PIL was 1.4 ms of a 10 ms frame).
    """

    def __init__(self, font: ImageFont.ImageFont | ImageFont.FreeTypeFont, height: int) -> None:
        self.font, self.height = font, height
        self.advance = max(1, int(math.ceil(font.getlength("M"))))
        self.cells: dict[str, np.ndarray] = {}

    def cell(self, char: str) -> np.ndarray:
        cell = self.cells.get(char)
        if cell is None:
            image = Image.new("L", (self.advance, self.height))
            ImageDraw.Draw(image).text((0, 0), char, fill=255, font=self.font)
            # 0..256 so that ``x * alpha >> 8`` is exact at full coverage.
            cell = np.asarray(image, dtype=np.uint16) + (np.asarray(image) > 127)
            self.cells[char] = cell
        return cell

    def line(self, text: str) -> np.ndarray:
        """Coverage (0..256) of ``text``, ``(height, len(text) * advance)``."""
        if not text:
            return np.zeros((self.height, 0), np.uint16)
        return np.concatenate([self.cell(c) for c in text], axis=1)
