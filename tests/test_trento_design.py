"""The paper's designs on the trento rig's model (``--gains corrected-trento``): the shipped
files are a fresh corrected synthesis on the trento preset's eq. (1) parameters, which
they record (as ``corrected-quanser`` is on the quanser preset's)."""

from __future__ import annotations

import numpy as np
import pytest

from heli_mj.plants.presets import TRENTO


@pytest.mark.parametrize("design", ["integrated", "separated"])
def test_shipped_trento_gains_are_the_synthesis(design):
    from heli_mj_controllers import synthesis as S
    from heli_mj_controllers.gains import MATRIX_KEYS, SCALAR_KEYS, corrected_gains

    shipped = corrected_gains(design, "trento")
    assert shipped.design_params() == TRENTO.params
    fresh = (S.corrected_gains if design == "integrated" else S.corrected_separated_gains)(
        TRENTO.params
    )
    for key in MATRIX_KEYS:
        a, b = getattr(shipped, key), getattr(fresh, key)
        assert np.abs(a - b).max() <= 1e-6 * max(1.0, np.abs(b).max()), key
    for key in SCALAR_KEYS:
        assert getattr(shipped, key) == pytest.approx(getattr(fresh, key), rel=1e-6), key


def test_trento_eq1_terms_follow_from_the_benchmark():
    """K_f = c p2+ (the thrust map's slope above its knee, N per motor volt), m_h L_a =
    m1 d1 + m3 d2, J_eps and J_p of the point masses at pitch 0 (written out here)."""
    l1, l2, l3, d1, d2, m2, m3 = 0.52, 0.65, 0.18, 0.192, 0.00285, 1.00337277, 0.77109008
    m1 = l2 / l1 * (m2 + m3)
    p = TRENTO.params
    assert p.K_f == pytest.approx(1.2722661 * 0.111111, rel=1e-12)
    assert p.m_h * p.L_a == pytest.approx(m1 * d1 + m3 * d2, rel=1e-12)
    assert p.J_eps == pytest.approx(
        m1 * (l1**2 + d1**2) + m2 * l2**2 + m3 * (l2**2 + d2**2), rel=1e-12
    )
    assert p.J_p == pytest.approx(m3 * (l3**2 + d2**2), rel=1e-12)
    assert (p.L_a, p.L_h) == (l2, l3)
