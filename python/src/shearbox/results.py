"""Reading the result files of ``shearbox run`` and ``shearbox sweep``."""

from __future__ import annotations

import json
import os
from typing import Any, Dict, Tuple

import pandas as pd


# pandas < 3 parses floats approximately unless asked for round_trip; pandas 3 parses them
# exactly by default and deprecates the argument.
_EXACT = {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}


def read_csv_exact(path: object) -> pd.DataFrame:
    """``pandas.read_csv`` with every float read back to the bits shearbox wrote (shortest
    round-trip decimals)."""
    return pd.read_csv(path, **_EXACT)


def _csv(path: str) -> pd.DataFrame:
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path}: no such file")
    return read_csv_exact(path)


def load_run(directory: object) -> Tuple[Dict[str, Any], pd.DataFrame]:
    """``(summary, timeseries)`` of a run's output folder: summary.json as a dict and
    timeseries.csv (one row per bin: phase, t0, t1, temperature, stresses, collision_rate,
    kinetic_energy, energy_residual) as a DataFrame, floats read bit for bit."""
    d = os.fspath(directory)
    summary_path = os.path.join(d, "summary.json")
    if not os.path.isfile(summary_path):
        raise FileNotFoundError(f"{summary_path}: no such file (not a shearbox run folder?)")
    with open(summary_path, encoding="utf-8") as f:
        summary = json.load(f)
    return summary, _csv(os.path.join(d, "timeseries.csv"))


def load_sweep(directory: object) -> pd.DataFrame:
    """sweep.csv of a sweep's output folder (or the path of a sweep.csv itself) as a
    DataFrame, one row per finished point, floats read bit for bit."""
    d = os.fspath(directory)
    path = d if os.path.isfile(d) else os.path.join(d, "sweep.csv")
    return _csv(path)
