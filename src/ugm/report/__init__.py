"""Results tables from ugm's offline wandb runs.

wandb 0.31 writes an offline run as one transaction log, `offline-run-*/run-<id>.wandb`, and
ships no Python reader for it; `read_run` reads it with wandb's own protobuf classes.
`build_tables` turns task and correspondence evaluation runs into Markdown tables shaped like
the paper's Tables 1-4; `ugm-report` (or `make tables`) writes them to a file.
"""

from ugm.report._log import RunFileError, TruncatedRunWarning
from ugm.report._run import Run, find_runs, read_run
from ugm.report._tables import build_tables

__all__ = [
    "Run",
    "RunFileError",
    "TruncatedRunWarning",
    "build_tables",
    "find_runs",
    "read_run",
]
