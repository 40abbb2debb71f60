r"""The measurement chain: what reaches the controller from the true state.

Each control period the true state ``x = [eps, p, eps', p', lambda, lambda']`` passes
through named stages, each a pure function of numbers (numba-compatible) with its own
test:

1. :func:`quantise` -- encoder quantisation of the three angles: an incremental
   encoder of ``counts`` per revolution reads ``floor(theta / q) q`` with the step
   ``q = 2 pi / counts`` (0 counts: the exact angle).
2. sensor faults (:mod:`heli_mj.sensing.faults`) on the angle readings.
3. rates: the true rates (a rate sensor, as the paper assumes), or
   :func:`differentiate`: a filtered derivative of the (quantised, faulted) angle,
   ``H(s) = wc s / (s + wc)``, discretised by the bilinear (Tustin) transform

   .. math::

      H(z) = \frac{w_c \frac{2}{T}\,(1 - z^{-1})}
                  {(\frac{2}{T} + w_c) + (w_c - \frac{2}{T})\,z^{-1}},

   started at rest on the first reading.
4. sensor faults on the rate readings.
5. additive Gaussian noise (``noise_std`` on every channel), drawn up front per run.
6. :func:`lowpass` -- the paper's first-order filter ``1/(s/(2 pi f0) + 1)``, sampled
   exactly for a held input: ``yf[k] = a yf[k-1] + (1 - a) m[k]``, ``a = exp(-2 pi f0 Ts)``,
   started at the first sample (a sensor that was already running).
7. a measurement delay of whole control periods (the first reading is held until
   the delayed ones arrive).

The paper's chain (Section 6) is noise then the 7 Hz filter on true states:
:data:`PAPER` (the default). The printed filter ``1/(2 pi f0 s + 1)`` would be a 44 s
time constant; the consistent reading is ``tau = 1/(2 pi f0) = 22.7 ms``
(docs/paper-notes.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from heli_mj.sensing.faults import apply_sensor_faults
from heli_mj_controllers._jit import jit

ChannelName = Literal["elevation", "pitch", "elevation_rate", "pitch_rate", "travel", "travel_rate"]
CHANNELS: tuple[ChannelName, ...] = get_args(ChannelName)
"""The six measured channels, in the order of the state."""
ANGLE_CHANNELS = (0, 1, 4)
RATE_CHANNELS = (2, 3, 5)
RateSource = Literal["true", "estimated"]
RATE_SOURCES: tuple[RateSource, ...] = get_args(RateSource)
#: Second word of the seed of the noise-burst draws (ASCII "burs"): their own stream,
#: apart from the additive noise (:meth:`SensorChain.burst`).
BURST_STREAM = 0x62757273

# Offsets in the packed constants of :func:`sense`.
SC_A, SC_COUNTS, SC_RATE_EST, SC_B0, SC_A1, SC_DELAY, SC_PLAIN, SC_LEN = 0, 1, 4, 5, 6, 7, 8, 9
# Sensor state: filter (6), last angle reading (3), last rate estimate (3), started flag,
# then the delay line (6 x (delay + 1)), then per-fault state (2 per sensor fault).
SS_YF, SS_PREV, SS_DIFF, SS_STARTED, SS_DELAY = 0, 6, 9, 12, 13


@dataclass(frozen=True)
class SensorChain:
    """The configuration of the measurement chain (see the module docstring).

    Attributes:
        noise_std: Standard deviation of the additive noise on every channel
            (rad, rad/s); the paper's 0.001.
        filter_hz: Corner of the first-order low-pass, Hz; 0 or ``inf``: no filter.
        encoder_counts: Counts per revolution of the elevation, pitch and travel
            encoders; 0: exact angles (the paper).
        rate_source: ``"true"`` (a rate sensor, the paper) or ``"estimated"``
            (filtered differentiation of the angle readings).
        rate_filter_hz: Corner ``wc / 2 pi`` of the differentiator, Hz.
        delay_periods: Whole control periods between sampling and the controller.
    """

    noise_std: float = 0.001
    filter_hz: float = 7.0
    encoder_counts: tuple[int, int, int] = (0, 0, 0)
    rate_source: str = "true"
    rate_filter_hz: float = 20.0
    delay_periods: int = 0

    def constants(self, Ts: float) -> np.ndarray:
        """The packed constants of :func:`sense` at sample time ``Ts``."""
        c = np.zeros(SC_LEN)
        c[SC_A] = filter_coefficient(Ts, self.filter_hz)
        c[SC_COUNTS : SC_COUNTS + 3] = self.encoder_counts
        c[SC_RATE_EST] = 1.0 if self.rate_source == "estimated" else 0.0
        c[SC_B0], c[SC_A1] = differentiator_coefficients(Ts, self.rate_filter_hz)
        c[SC_DELAY] = self.delay_periods
        c[SC_PLAIN] = float(self.is_paper_like)
        return c

    @property
    def is_paper_like(self) -> bool:
        """Noise and filter on true states only (no quantisation, estimation or delay)."""
        return (
            not any(self.encoder_counts) and self.rate_source == "true" and self.delay_periods == 0
        )

    def state_size(self, n_faults: int) -> int:
        return SS_DELAY + 6 * (self.delay_periods + 1) + 2 * n_faults

    def measure(
        self, x: np.ndarray, Ts: float, seed: int = 0, fault_table: np.ndarray | None = None
    ) -> np.ndarray:
        """The chain's output for a sequence of true states ``x`` (n, 6) (or (n, 4)).

        The same stage the loop runs, one row at a time (for tests and plots of the
        chain alone); returns (n, 6).
        """
        x = np.asarray(x, dtype=np.float64)
        if x.shape[1] == 4:
            x = np.hstack([x, np.zeros((x.shape[0], 2))])
        n = x.shape[0]
        table = np.zeros((0, 8)) if fault_table is None else np.ascontiguousarray(fault_table)
        noise = self.noise(n, seed)
        burst = self.burst(n, seed)
        c = self.constants(Ts)
        st = np.zeros(self.state_size(table.shape[0]))
        out = np.empty((n, 6))
        for k in range(n):
            sense(k, k * Ts, np.ascontiguousarray(x[k]), c, st, noise, table, burst, out[k])
        return out

    def burst(self, n: int, seed: int) -> np.ndarray:
        """The whole run's standard normal draws of a noise-burst fault, (n, 6), from their
        own stream of ``seed`` (:data:`BURST_STREAM`): independent of :meth:`noise`."""
        return np.random.default_rng([int(seed), BURST_STREAM]).standard_normal((n, 6))

    def noise(self, n: int, seed: int) -> np.ndarray:
        """The whole run's additive noise, (n, 6), drawn up front (reproducible bit for bit).

        The paper's four channels are drawn first, as one (n, 4) block, then the travel
        channels: adding travel did not change the noise of a given seed.
        """
        rng = np.random.default_rng(seed)
        paper = rng.normal(0.0, 1.0, size=(n, 4)) * self.noise_std
        travel = rng.normal(0.0, 1.0, size=(n, 2)) * self.noise_std
        return np.ascontiguousarray(np.hstack([paper, travel]))


PAPER = SensorChain()
"""The paper's chain: 0.001 noise, then the 7 Hz filter, on true states."""


def filter_coefficient(Ts: float, filter_hz: float) -> float:
    """``a = exp(-Ts 2 pi f0)``; ``filter_hz <= 0`` or ``inf`` means no filter (a = 0)."""
    if filter_hz <= 0.0 or math.isinf(filter_hz):
        return 0.0
    return math.exp(-Ts * 2.0 * math.pi * filter_hz)


def differentiator_coefficients(Ts: float, rate_filter_hz: float) -> tuple[float, float]:
    """``(b0, a1)`` of the Tustin differentiator: ``d[k] = b0 (u[k] - u[k-1]) - a1 d[k-1]``.

    With ``wc = 2 pi f`` and ``K = 2/Ts``: ``b0 = wc K / (K + wc)``, ``a1 = (wc - K) / (K + wc)``.
    """
    wc = 2.0 * math.pi * rate_filter_hz
    K = 2.0 / Ts
    return wc * K / (K + wc), (wc - K) / (K + wc)


@jit
def quantise(theta: float, counts: float) -> float:
    """An incremental encoder's reading ``floor(theta / q) q``, ``q = 2 pi / counts``."""
    if counts <= 0.0:
        return theta
    q = 2.0 * math.pi / counts
    return math.floor(theta / q) * q


@jit
def differentiate(u: float, u_prev: float, d_prev: float, b0: float, a1: float) -> float:
    """One sample of the Tustin differentiator (see :func:`differentiator_coefficients`)."""
    return b0 * (u - u_prev) - a1 * d_prev


@jit
def lowpass(yf: float, m: float, a: float) -> float:
    """One sample of the first-order low-pass: ``a yf + (1 - a) m``."""
    return a * yf + (1.0 - a) * m


@jit
def sense(
    k: int,
    t: float,
    x: np.ndarray,
    c: np.ndarray,
    st: np.ndarray,
    noise: np.ndarray,
    faults: np.ndarray,
    burst: np.ndarray,
    y_out: np.ndarray,
) -> None:
    """The measurement of period ``k`` (time ``t``) from the true state ``x``, into ``y_out``.

    ``c``: :meth:`SensorChain.constants`; ``st``: the chain's state (zeros before the
    first sample); ``noise``: the run's (n, 6) noise; ``faults``: the sensor-fault table
    (:mod:`heli_mj.sensing.faults`); ``burst``: (n, 6) standard normal draws for
    noise-burst faults (may have 0 rows when there is none).
    """
    if c[SC_PLAIN] != 0.0 and faults.shape[0] == 0:
        sense_paper(k, x, c, st, noise, y_out)
    else:
        sense_chain(k, t, x, c, st, noise, faults, burst, y_out)


@jit
def sense_paper(
    k: int, x: np.ndarray, c: np.ndarray, st: np.ndarray, noise: np.ndarray, y_out: np.ndarray
) -> None:
    """:func:`sense` for the paper's chain (stages 5 and 6 only)."""
    started = st[SS_STARTED] != 0.0
    a = c[SC_A]
    for i in range(6):
        m = x[i] + noise[k, i]
        if started and a != 0.0:
            m = lowpass(st[SS_YF + i], m, a)
        st[SS_YF + i] = m
        y_out[i] = m
    st[SS_STARTED] = 1.0


@jit
def sense_chain(
    k: int,
    t: float,
    x: np.ndarray,
    c: np.ndarray,
    st: np.ndarray,
    noise: np.ndarray,
    faults: np.ndarray,
    burst: np.ndarray,
    y_out: np.ndarray,
) -> None:
    """:func:`sense` with every stage."""
    started = st[SS_STARTED] != 0.0
    raw = np.empty(6)
    for i in range(6):
        raw[i] = x[i]
    for j in range(3):
        ch = 0 if j == 0 else (1 if j == 1 else 4)
        raw[ch] = quantise(x[ch], c[SC_COUNTS + j])
    nf = faults.shape[0]
    fstate = st[st.shape[0] - 2 * nf :]
    apply_sensor_faults(faults, t, k, raw, burst, fstate, True)
    if c[SC_RATE_EST] != 0.0:
        for j in range(3):
            ch = 0 if j == 0 else (1 if j == 1 else 4)
            rate_ch = 2 if j == 0 else (3 if j == 1 else 5)
            if started:
                d = differentiate(raw[ch], st[SS_PREV + j], st[SS_DIFF + j], c[SC_B0], c[SC_A1])
            else:
                d = 0.0
            st[SS_PREV + j] = raw[ch]
            st[SS_DIFF + j] = d
            raw[rate_ch] = d
    apply_sensor_faults(faults, t, k, raw, burst, fstate, False)
    a = c[SC_A]
    for i in range(6):
        m = raw[i] + noise[k, i]
        if started and a != 0.0:
            st[SS_YF + i] = lowpass(st[SS_YF + i], m, a)
        else:
            st[SS_YF + i] = m
    slots = int(c[SC_DELAY]) + 1  # delay line: y[k] = yf[k - delay]
    slot = k % slots
    for s_ in range(slots if not started else 1):  # first reading fills the line
        dst = SS_DELAY + 6 * (s_ if not started else slot)
        for i in range(6):
            st[dst + i] = st[SS_YF + i]
    src = SS_DELAY + 6 * ((k + 1) % slots)
    for i in range(6):
        y_out[i] = st[src + i]
    st[SS_STARTED] = 1.0
