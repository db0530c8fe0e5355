"""tools/mag_study.py's --set: a setting reaches the default's configuration and only it (not the
report's filter, not the simulator's data), and a bad one is refused before any run starts."""
from __future__ import annotations

import pytest

from insfusion import Config


@pytest.fixture(scope="module")
def study(tool):
    return tool("mag_study")


def test_a_setting_is_read_as_toml(study):
    assert study.parse_setting("mag.bias_time_s=1e9") == {"mag": {"bias_time_s": 1e9}}
    assert study.parse_setting("filter.mag_bias_states = false") == {"filter": {"mag_bias_states": False}}
    assert study.parse_setting("mag.field_error_sigma_nT=[10, 20, 30]") == {"mag": {"field_error_sigma_nT": [10, 20, 30]}}


@pytest.mark.parametrize("text", ["mag.bias_time_s", "bias_time_s=1", "mag.=1", "mag.bias_time_s=abc"])
def test_a_malformed_setting_is_refused_by_name(study, text):
    with pytest.raises(ValueError, match="--set"):
        study.parse_setting(text)


def test_the_setting_changes_the_default_and_nothing_else(study):
    base = study.sim_config("drawn")
    settings = {"filter": {"mag_bias_states": False}, "mag": {"field_error_sigma_nT": [10.0, 20.0, 30.0]}}
    default = study.filter_config("default", base, settings)
    assert default.filter.mag_bias_states is False
    assert default.mag.field_error_sigma_nT == (10.0, 20.0, 30.0)
    assert default.mag.field_error_draw is True                 # the rest of base kept
    assert base.mag.field_error_sigma_nT == Config.preset("paper").mag.field_error_sigma_nT   # the simulator's
    report = study.filter_config("report_15_state", base, settings)
    assert report == study.filter_config("report_15_state", base, {})


def test_an_invalid_value_stops_the_study_before_it_runs(study, capsys):
    with pytest.raises(SystemExit):
        study.main(["--set", "mag.bias_time_s=-1", "--runs", "1"])
    assert "bias_time_s" in capsys.readouterr().err


def _run(refused: bool, roll_pitch_rms: float) -> dict:
    """One run's result as mag_study.one gives it, for one filter: only roll/pitch set."""
    metrics = {"roll_pitch_deg": {"rms": roll_pitch_rms, "max": roll_pitch_rms, "p95": roll_pitch_rms,
                                  "ms": roll_pitch_rms ** 2}}
    return {"calibration_refused": refused,
            "default": {"all": metrics, "late": metrics, "nees": {"attitude": 3.0}}}


def test_the_logs_magcal_accepted_get_rows_of_their_own(study):
    """A refused log runs uncalibrated and may dominate the case's rows; <case>_accepted holds the
    others alone (here the mean RMS of 0.05 and 0.07, where the refused 1.2 makes the case 0.44)."""
    results = [("soft_3_cal", _run(False, 0.05)), ("soft_3_cal", _run(True, 1.2)), ("soft_3_cal", _run(False, 0.07)),
               ("exact", _run(False, 0.04))]
    table = study.tables(results, ["exact", "soft_3_cal"], ["default"])
    assert table["soft_3_cal"]["calibration_refused"] == 1
    assert table["soft_3_cal"]["default"]["late"]["roll_pitch_deg"] == pytest.approx((0.05 + 1.2 + 0.07) / 3)
    assert table["soft_3_cal_accepted"]["default"]["late"]["roll_pitch_deg"] == pytest.approx(0.06)
    assert "exact_accepted" not in table                        # nothing refused there
