import pytest
from dask import distributed  # the dask extra, installed by tools/install.sh

from insfusion import Config
from insfusion.evaluation.montecarlo import run_study


def test_study_on_local_dask_cluster():
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, host="127.0.0.1",
                                  protocol="tcp", dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        table = run_study(Config.preset("paper"), ["static", "urban"], 1, duration_s=20,
                          scheduler=cluster.scheduler_address, series=False, progress=False)
    local = run_study(Config.preset("paper"), ["static", "urban"], 1, duration_s=20, jobs=1, series=False,
                      progress=False)
    assert table["seeds"] == local["seeds"]
    assert table["insfusion"] == pytest.approx(local["insfusion"])
