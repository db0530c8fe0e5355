import json

from insfusion.cli import main
from insfusion.evaluation.metrics import TABLE_KEYS


def test_reproduce_json_schema(tmp_path):
    out = tmp_path / "t.json"
    rc = main(["reproduce", "--runs", "1", "--modes", "urban", "static", "--duration", "60", "--jobs", "1",
               "--quiet", "--json", str(out), "--report", str(tmp_path / "rep")])
    assert rc == 0
    data = json.loads(out.read_text())
    for key in ("paper", "insfusion", "gnss_only", "ins_only", "nees", "runs", "modes"):
        assert key in data
    for table in ("paper", "insfusion", "gnss_only", "ins_only"):
        assert set(TABLE_KEYS) <= set(data[table])
    assert data["runs"] == 1 and data["modes"] == ["urban", "static"]
    assert data["paper"]["horizontal_position_m"] == 2.77
    assert data["gnss_only"]["heading_deg"] is None
    assert data["insfusion"]["horizontal_position_m"] > 0
    assert {"position", "velocity", "attitude", "bounds_95"} <= set(data["nees"])
    assert (tmp_path / "rep" / "report.md").is_file() and (tmp_path / "rep" / "errors.png").is_file()
    # the smoother's row beside the filter's, with its own NEES, in the JSON and the report
    assert set(data["smoothed"]) == set(data["insfusion"])
    assert 0 < data["smoothed"]["velocity_m_s"] < data["insfusion"]["velocity_m_s"]
    assert {"position", "velocity", "attitude", "bounds_95"} <= set(data["nees_smoothed"])
    report = (tmp_path / "rep" / "report.md").read_text()
    assert "insfusion smoothed" in report and "NEES of the smoother" in report


def test_reproduce_no_smooth_leaves_the_smoother_out(tmp_path):
    out = tmp_path / "t.json"
    assert main(["reproduce", "--runs", "1", "--modes", "urban", "--duration", "30", "--jobs", "1", "--quiet",
                 "--no-compare", "--no-smooth", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert "smoothed" not in data and "nees_smoothed" not in data


def test_run_smooth_writes_smoothed_csv_with_the_solution_columns(tmp_path):
    assert main(["simulate", "--mode", "urban", "--seed", "4", "--duration", "40", "--out", str(tmp_path / "ds")]) == 0
    assert main(["run", str(tmp_path / "ds"), "--out", str(tmp_path / "sol"), "--smooth"]) == 0
    solution = (tmp_path / "sol" / "solution.csv").read_text().splitlines()
    smoothed = (tmp_path / "sol" / "smoothed.csv").read_text().splitlines()
    assert smoothed[0] == solution[0] and len(smoothed) == len(solution)
    assert smoothed[1] != solution[1] and smoothed[-1] == solution[-1]   # the smoother ends on the filter
    assert main(["evaluate", str(tmp_path / "sol" / "smoothed.csv"), "--truth", str(tmp_path / "ds")]) == 0


def test_evaluate_and_plot_on_written_files(tmp_path, capsys):
    assert main(["simulate", "--mode", "urban", "--seed", "4", "--duration", "40", "--out", str(tmp_path / "ds")]) == 0
    assert main(["run", str(tmp_path / "ds"), "--out", str(tmp_path / "sol")]) == 0
    js = tmp_path / "e.json"
    assert main(["evaluate", str(tmp_path / "sol" / "solution.csv"), "--truth", str(tmp_path / "ds"),
                 "--json", str(js)]) == 0
    data = json.loads(js.read_text())
    assert set(TABLE_KEYS) == set(data["metrics"])
    assert 0 < data["metrics"]["horizontal_position_m"]["rms"] < 20
    assert data["nees"]["position"] > 0
    assert main(["plot", str(tmp_path / "sol"), "--truth", str(tmp_path / "ds" / "truth.csv"),
                 "--out", str(tmp_path / "plot")]) == 0
    assert (tmp_path / "plot" / "errors.png").is_file()


def test_evaluate_rejects_unmatched_times(tmp_path, capsys):
    assert main(["simulate", "--mode", "static", "--seed", "1", "--duration", "5", "--out", str(tmp_path / "ds")]) == 0
    assert main(["run", str(tmp_path / "ds"), "--out", str(tmp_path / "sol")]) == 0
    truth = tmp_path / "ds" / "truth.csv"
    lines = truth.read_text().splitlines()
    truth.write_text("\n".join(lines[:1] + lines[1::2]) + "\n")      # drop every other epoch
    assert main(["evaluate", str(tmp_path / "sol"), "--truth", str(truth)]) == 2
    assert "no truth epoch" in capsys.readouterr().err


def test_run_noise_from_data_says_which_noise_it_used(tmp_path):
    assert main(["simulate", "--mode", "urban", "--seed", "2", "--duration", "30", "--preset", "consumer",
                 "--out", str(tmp_path / "ds")]) == 0
    assert main(["run", str(tmp_path / "ds"), "--out", str(tmp_path / "quiet"), "--preset", "tactical"]) == 0
    summary = (tmp_path / "quiet" / "summary.txt").read_text()
    assert "IMU white noise measured on the data" in summary and "WARNING" in summary
    assert main(["run", str(tmp_path / "ds"), "--out", str(tmp_path / "data"), "--preset", "tactical",
                 "--noise-from-data"]) == 0
    summary = (tmp_path / "data" / "summary.txt").read_text()
    assert "IMU white noise used" in summary and "WARNING" not in summary


def test_an_unexpected_error_is_one_line_and_debug_shows_the_traceback(tmp_path, capsys, monkeypatch):
    import pytest
    import insfusion.engine

    def broken(*args, **kwargs):
        raise KeyError("no such thing")
    assert main(["simulate", "--mode", "urban", "--seed", "4", "--duration", "5", "--out", str(tmp_path / "ds")]) == 0
    monkeypatch.setattr(insfusion.engine, "run", broken)
    assert main(["run", str(tmp_path / "ds"), "--out", str(tmp_path / "sol")]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unexpected error (KeyError" in err[0] and "--debug" in err[0]
    with pytest.raises(KeyError):
        main(["run", str(tmp_path / "ds"), "--out", str(tmp_path / "sol"), "--debug"])
    with pytest.raises(KeyError):
        main(["--debug", "run", str(tmp_path / "ds"), "--out", str(tmp_path / "sol")])
    # errors of ours stay one line too, and --debug shows where they came from
    assert main(["run", str(tmp_path / "nothing"), "--out", str(tmp_path / "sol")]) == 2
