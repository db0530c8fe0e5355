"""evaluate, plot and reproduce on input that leaves nothing to measure: a clear error, not an
IndexError from inside (a header-only solution.csv) or a table of NaN with exit 0 (a --skip beyond
the run); --skip must be a finite number of seconds, 0 or more."""
import pytest

import insfusion
from insfusion import Config
from insfusion.cli import main
from insfusion.dataset import write_dataset


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    base = tmp_path_factory.mktemp("ev")
    config = Config.preset("paper")
    ds = write_dataset(insfusion.simulate(config, mode="urban", seed=3, duration_s=20.0), base / "ds")
    assert main(["run", str(ds), "--out", str(base / "out")]) == 0
    return ds, base / "out"


def test_a_header_only_solution_names_the_file(run_folder, tmp_path, capsys):
    ds, out = run_folder
    empty = tmp_path / "solution.csv"
    empty.write_text((out / "solution.csv").read_text().splitlines()[0] + "\n")
    for command in (["evaluate", str(empty), "--truth", str(ds)],
                    ["plot", str(empty), "--truth", str(ds), "--out", str(tmp_path / "plot")]):
        assert main(command) == 2
        assert f"{empty}: no epochs (a header line and no rows)" in capsys.readouterr().err


def test_a_skip_beyond_the_run_is_refused(run_folder, capsys):
    ds, out = run_folder
    assert main(["evaluate", str(out), "--truth", str(ds), "--skip", "1e9"]) == 2
    assert "--skip 1e+09 s leaves no epochs (the solution spans 20.0 s)" in capsys.readouterr().err
    assert main(["reproduce", "--runs", "1", "--modes", "urban", "--duration", "20", "--skip", "30"]) == 2
    assert "--skip 30 s leaves no epochs of runs of 20 s" in capsys.readouterr().err


@pytest.mark.parametrize("skip", ["nan", "inf", "-1", "abc"])
def test_skip_is_a_finite_non_negative_number(run_folder, skip, capsys):
    ds, out = run_folder
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", str(out), "--truth", str(ds), "--skip", skip])
    assert exc.value.code == 2
    assert "argument --skip: expected a finite number of seconds, 0 or more" in capsys.readouterr().err
