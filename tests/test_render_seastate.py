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


@pytest.mark.parametrize("spectrum", ["pierson-moskowitz", "jonswap"])
@pytest.mark.parametrize("row", [r for r in ss.THESIS_TABLE_5_2 if r.kind == "irregular"], ids=lambda r: f"row{r.row}")
def test_irregular_sea_has_the_stated_significant_amplitudes_over_30_minutes(spectrum, row):
    # the significant amplitude is 2 sqrt(m0) (half of H_s = 4 sqrt(m0)); the thesis's
    # irregular rows give heave, roll and pitch amplitudes that the motion must reproduce
    t = np.arange(0.0, 1800.0, 0.05)
    m = ss.deck_motion(t, amplitude_m=row.amplitude_m, frequency_hz=row.frequency_hz,
                       roll_amplitude_deg=row.roll_amplitude_deg, pitch_amplitude_deg=row.pitch_amplitude_deg,
                       kind="irregular", spectrum=spectrum, seed=7)
    assert ss.significant_amplitude(m.heave_m) == pytest.approx(row.amplitude_m, rel=0.05)
    assert ss.significant_amplitude(np.degrees(m.pitch_rad)) == pytest.approx(row.pitch_amplitude_deg, rel=0.05)
    assert ss.significant_amplitude(np.degrees(m.roll_rad)) == pytest.approx(row.roll_amplitude_deg, rel=0.05)
    # the largest excursion of a Gaussian sea in 30 minutes (about 570 waves) is about
    # sqrt(2 ln N) / 2 ~ 1.8 significant amplitudes, never the 4-5x of summing full modes
    assert np.max(np.abs(np.degrees(m.pitch_rad))) < 2.5 * row.pitch_amplitude_deg
    # the energy peaks at the dominant mode's frequency
    freqs = np.fft.rfftfreq(len(t), 0.05)
    power = np.abs(np.fft.rfft(m.heave_m)) ** 2
    smooth = np.convolve(power, np.ones(201) / 201, mode="same")
    assert freqs[np.argmax(smooth)] == pytest.approx(row.frequency_hz, rel=0.15)


def test_spectra_follow_their_formulas_and_jonswap_is_the_more_peaked():
    fp = 0.3
    f = np.linspace(0.15, 0.9, 2000)
    pm = ss.wave_spectrum(f, fp)
    # Pierson-Moskowitz peaks at fp: d/df [f^-5 exp(-5/4 (fp/f)^4)] = 0 there
    assert f[np.argmax(pm)] == pytest.approx(fp, abs=0.001)
    js = ss.wave_spectrum(f, fp, "jonswap", 3.3)
    # at the peak the enhancement is gamma; far from it JONSWAP is Pierson-Moskowitz
    assert ss.wave_spectrum(fp, fp, "jonswap", 3.3) / ss.wave_spectrum(fp, fp) == pytest.approx(3.3)
    assert js[-1] / pm[-1] == pytest.approx(1.0, abs=1e-6)
    near = np.abs(f - fp) < 0.1 * fp
    assert js[near].sum() / js.sum() > pm[near].sum() / pm.sum()
    assert np.allclose(ss.wave_spectrum(f, fp, "jonswap", 1.0), pm)
    with pytest.raises(DeckmarkError, match="spectrum"):
        ss.wave_spectrum(f, fp, "bretschneider")


def test_irregular_motion_is_seeded():
    t = np.arange(0, 200, 0.05)
    kw = dict(amplitude_m=0.22, frequency_hz=0.315, roll_amplitude_deg=0.61, pitch_amplitude_deg=4.48,
              kind="irregular")
    a, b, c = ss.deck_motion(t, seed=1, **kw), ss.deck_motion(t, seed=1, **kw), ss.deck_motion(t, seed=2, **kw)
    assert np.array_equal(a.heave_m, b.heave_m) and not np.allclose(a.heave_m, c.heave_m)


def test_thesis_hover_irregular_rows_stay_within_their_amplitudes():
    # the scenes the bench renders: the thesis-hover rows at times over the 30 s it samples
    from deckmark.render.geometry import _deck_state
    from deckmark.render.load import load_scene

    base = {"camera": {"preset": "jevois-ar0135-125deg"}, "marker": {"array": "thesis_48h12_24in"}}
    for row in (r for r in ss.THESIS_TABLE_5_2 if r.kind == "irregular"):
        wave = {"kind": "irregular", "amplitude_m": row.amplitude_m, "frequency_hz": row.frequency_hz,
                "roll_amplitude_deg": row.roll_amplitude_deg, "pitch_amplitude_deg": row.pitch_amplitude_deg}
        pitches, heaves = [], []
        for seed in range(40):
            spec = load_scene({**base, "seed": seed, "motion": {"wave": wave, "time_s": 0.75 * seed}},
                              source="test")
            _, pitch, heave, _ = _deck_state(spec, spec.motion.time_s)
            pitches.append(math.degrees(pitch))
            heaves.append(heave)
        # 22-27 degrees and 0.7-0.8 m before; now within 2.5 significant amplitudes
        assert np.max(np.abs(pitches)) < 2.5 * row.pitch_amplitude_deg
        assert np.max(np.abs(heaves)) < 2.5 * row.amplitude_m
        assert ss.significant_amplitude(pitches) == pytest.approx(row.pitch_amplitude_deg, rel=0.35)


