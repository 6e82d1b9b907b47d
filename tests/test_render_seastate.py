"""Sea-state data and deck motion (thesis Tables 5.1, 5.2, 6.1; eqs. 5.3-5.6)."""

import math

import numpy as np
import pytest

from deckmark.errors import DeckmarkError
from deckmark.render import seastate as ss


def test_scale_factor_is_the_hull_length_ratio():
    # thesis eq. 5.3: 505 ft / 19.5 ft = 25.90
    assert ss.DDG51_SCALE == pytest.approx(505 / 19.5, abs=0.005)


def test_froude_scale_laws():
    a, f = ss.froude_scale(0.15, 0.5)
    assert a == pytest.approx(25.9 * 0.15)
    assert f == pytest.approx(0.5 / math.sqrt(25.9))
    assert ss.froude_unscale(a, f) == pytest.approx((0.15, 0.5))


@pytest.mark.parametrize("table", [ss.THESIS_TABLE_5_2, ss.THESIS_TABLE_6_1])
def test_thesis_tables_follow_froude_scaling_except_table_5_2_row_1(table):
    for row in table[1:]:
        a, f = ss.froude_scale(row.amplitude_m, row.frequency_hz)
        # amplitudes are printed to 0.1 m at full scale
        assert abs(a - row.amplitude_scaled_m) <= 0.051, row
        if table is ss.THESIS_TABLE_5_2 and row.row == 1:
            # printed 0.100 Hz, but 0.660 / sqrt(25.9) = 0.130 Hz (ARCHITECTURE.md)
            assert f == pytest.approx(0.1297, abs=5e-4)
            assert abs(f - row.frequency_scaled_hz) > 0.02
        else:
            assert f == pytest.approx(row.frequency_scaled_hz, abs=6e-4), row


def test_wmo_table_and_codes():
    assert len(ss.WMO_SEA_STATES) == 10
    assert ss.WMO_SEA_STATES[5]["amplitude_m"] == (2.5, 4.0)       # Table 5.1
    assert ss.WMO_SEA_STATES[4]["wind_mps"] == (8.0, 10.7)
    assert ss.sea_state_code(3.9) == 5 and ss.sea_state_code(0.05) == 1 and ss.sea_state_code(20.0) == 9
    # the thesis calls Table 6.1's last row (3.9 m scaled) "a scaled sea state of five"
    cond = ss.thesis_condition(5)
    assert (cond.table, cond.row, cond.roll_amplitude_deg, cond.pitch_amplitude_deg) == ("6.1", 6, 3.06, 6.05)
    with pytest.raises(DeckmarkError, match="sea state 9"):
        ss.thesis_condition(9)


def test_regular_deck_motion_has_the_given_amplitudes_and_period():
    t = np.linspace(0, 4, 4001)
    m = ss.deck_motion(t, amplitude_m=0.15, frequency_hz=0.5, roll_amplitude_deg=3.06, pitch_amplitude_deg=6.05)
    assert np.max(np.abs(m.heave_m)) == pytest.approx(0.15, rel=1e-4)
    assert np.degrees(np.max(np.abs(m.pitch_rad))) == pytest.approx(6.05, rel=1e-4)
    assert np.degrees(np.max(np.abs(m.roll_rad))) == pytest.approx(3.06, rel=1e-4)
    # one period is 2 s
    assert m.heave_m[0] == pytest.approx(m.heave_m[2000], abs=1e-12)
    spectrum = np.abs(np.fft.rfft(m.heave_m[:4000]))
    assert np.argmax(spectrum) == 2   # 2 cycles in 4 s


def test_irregular_deck_motion_dominant_mode_and_seed():
    t = np.arange(0, 200, 0.05)
    kw = dict(amplitude_m=0.22, frequency_hz=0.315, roll_amplitude_deg=0.61, pitch_amplitude_deg=4.48,
              kind="irregular", components=12)
    a, b, c = ss.deck_motion(t, seed=1, **kw), ss.deck_motion(t, seed=1, **kw), ss.deck_motion(t, seed=2, **kw)
    assert np.array_equal(a.heave_m, b.heave_m) and not np.allclose(a.heave_m, c.heave_m)
    freqs = np.fft.rfftfreq(len(t), 0.05)
    peak = freqs[np.argmax(np.abs(np.fft.rfft(a.heave_m)))]
    assert peak == pytest.approx(0.315, abs=0.01)
    # a sum of sinusoids whose largest term is the dominant mode's amplitude
    assert np.max(np.abs(a.heave_m)) > 0.22
