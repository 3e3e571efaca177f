"""Paths of the files the shearbox binary wrote for these tests (tests/python/run.sh sets them).

SHEARBOX_LOG         the MCAP log of a run with states and collisions
SHEARBOX_STATES_CSV  `shearbox replay LOG --export` of that log
SHEARBOX_RUN_DIR     that run's --out folder (summary.json, timeseries.csv)
SHEARBOX_SWEEP_DIR   a sweep's --out folder (optional: its test is skipped without it)
"""

import os

import pytest


def _path(name, required=True):
    value = os.environ.get(name)
    if not value:
        if required:
            pytest.fail(f"{name} is not set: run tests/python/run.sh", pytrace=False)
        pytest.skip(f"{name} is not set")
    return value


@pytest.fixture(scope="session")
def log_path():
    return _path("SHEARBOX_LOG")


@pytest.fixture(scope="session")
def states_csv():
    return _path("SHEARBOX_STATES_CSV")


@pytest.fixture(scope="session")
def run_dir():
    return _path("SHEARBOX_RUN_DIR")


@pytest.fixture(scope="session")
def sweep_dir():
    return _path("SHEARBOX_SWEEP_DIR", required=False)
