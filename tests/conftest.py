"""Where the tests find their data: tests/data (see its README), carried by the repository.

A missing file is an error, never a skip: a clone runs every test."""
from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parent / "data"


def _data_file(relative: str) -> Path:
    p = DATA / relative
    if not p.is_file():
        raise FileNotFoundError(f"test data {p} is missing: it is part of the repository (tests/data/README.md)")
    return p


@pytest.fixture(scope="session")
def wmm_dir() -> Path:
    return _data_file("wmm/WMM2025_TEST_VALUES.txt").parent


@pytest.fixture(scope="session")
def cubeorange_ulg() -> Path:
    return _data_file("logs/px4_cubeorange_stationary.ulg")


@pytest.fixture(scope="session")
def fmuv5_ulg() -> Path:
    return _data_file("logs/px4_fmuv5_stationary.ulg")


@pytest.fixture(scope="session")
def husky_bag() -> Path:
    return _data_file("logs/ros1_husky_drive.bag")
