"""Sensor faults: what a failing encoder, rate sensor or cable does to a reading.

A sensor fault acts on one measured channel (:data:`heli_mj.sensing.chain.CHANNELS`)
for ``onset <= t < end``, on the reading the sensor produces: for an angle, the
(quantised) encoder reading, before any rate is estimated from it; for a rate, the
rate sensor's reading or the rate estimate. Noise and the filter come after. With
local time ``tau = t - onset`` and the reading ``m``:

=============  ==========================================  ==========================
kind           faulty reading                              parameters
=============  ==========================================  ==========================
bias           ``m + b``                                   ``bias``
drift          ``m + c0 + c1 tau + c2 tau^2 + c3 tau^3``   ``coeffs`` (1-4)
scale          ``s m``                                     ``factor``
stuck          frozen: ``value`` if given, else the        ``value`` (optional)
               reading at onset
dropout        the last reading before onset (``hold``),   ``mode`` hold or zero
               or 0 (``zero``)
noise_burst    ``m + sigma n``, ``n`` standard normal      ``std``
               (its own seeded stream)
=============  ==========================================  ==========================

Faults on one channel apply in table order. The table is a (K, 8) float array
``[channel, kind, onset, end, p0, p1, p2, p3]`` (:func:`apply_sensor_faults` reads it);
the scenario file entries are ``[[sensor_fault]]`` tables (:mod:`heli_mj.scenario`).
"""

from __future__ import annotations

import numpy as np

from heli_mj_controllers._jit import jit

KINDS = ("bias", "drift", "scale", "stuck", "dropout", "noise_burst")
BIAS, DRIFT, SCALE, STUCK, DROPOUT, NOISE_BURST = range(6)
TABLE_COLUMNS = 8


@jit
def apply_sensor_faults(
    table: np.ndarray,
    t: float,
    k: int,
    m: np.ndarray,
    burst: np.ndarray,
    state: np.ndarray,
    angles: bool,
) -> None:
    """Apply the active faults of ``table`` to the readings ``m`` (6,) in place.

    ``angles`` selects the rows on angle channels (0, 1, 4) or on rate channels;
    ``state`` holds two numbers per row (captured flag, held value); ``burst`` the
    run's (n, 6) standard normal draws for noise bursts.
    """
    for f in range(table.shape[0]):
        ch = int(table[f, 0])
        is_angle = ch == 0 or ch == 1 or ch == 4
        if is_angle != angles:
            continue
        kind = int(table[f, 1])
        onset = table[f, 2]
        active = onset <= t and t < table[f, 3]
        if kind == DROPOUT and not active:
            state[2 * f] = 1.0
            state[2 * f + 1] = m[ch]  # the last good reading
            continue
        if kind == STUCK and not active:
            state[2 * f] = 0.0
            continue
        if not active:
            continue
        tau = t - onset
        if kind == BIAS:
            m[ch] = m[ch] + table[f, 4]
        elif kind == DRIFT:
            m[ch] = m[ch] + (
                ((table[f, 7] * tau + table[f, 6]) * tau + table[f, 5]) * tau + table[f, 4]
            )
        elif kind == SCALE:
            m[ch] = m[ch] * table[f, 4]
        elif kind == STUCK:
            if state[2 * f] == 0.0:
                state[2 * f] = 1.0
                state[2 * f + 1] = table[f, 5] if table[f, 4] != 0.0 else m[ch]
            m[ch] = state[2 * f + 1]
        elif kind == DROPOUT:
            if table[f, 4] != 0.0:
                m[ch] = 0.0
            elif state[2 * f] != 0.0:
                m[ch] = state[2 * f + 1]
        elif kind == NOISE_BURST:
            if burst.shape[0] > k:
                m[ch] = m[ch] + table[f, 4] * burst[k, ch]


def empty_table() -> np.ndarray:
    """A sensor-fault table with no faults."""
    return np.zeros((0, TABLE_COLUMNS))
