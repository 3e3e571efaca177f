"""Read shearbox's outputs into numpy and pandas.

- :func:`open_log`: an MCAP trajectory log (``shearbox run --mcap``): metadata, exact states,
  collisions and per-bin observables;
- :func:`load_run`: a run's ``summary.json`` and ``timeseries.csv``;
- :func:`load_sweep`: a sweep's ``sweep.csv``.
"""

from .errors import (
    CorruptLog,
    LogError,
    MissingChannel,
    MissingLog,
    NotAShearboxLog,
    TruncatedLog,
    UnsupportedLayout,
)
from .log import COLLISION_DTYPE, Log, State, decode_state, open_log
from .results import load_run, load_sweep, read_csv_exact

__version__ = "0.1.0"

__all__ = [
    "COLLISION_DTYPE",
    "CorruptLog",
    "Log",
    "LogError",
    "MissingChannel",
    "MissingLog",
    "NotAShearboxLog",
    "State",
    "TruncatedLog",
    "UnsupportedLayout",
    "decode_state",
    "load_run",
    "load_sweep",
    "open_log",
    "read_csv_exact",
]
