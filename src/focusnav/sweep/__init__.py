"""Parameter sweeps on Dask distributed, the result store, and the reproduction report.

Public API::

    from focusnav.sweep import SweepSpec, run_sweep, load_results
    spec = SweepSpec(["doorway"], range(10), 600.0, {"rig.height_m": [0.70, 0.82]})
    summary = run_sweep(spec, out="sweep-out", workers=2)
    df = load_results("sweep-out")

Dask, pyarrow and pandas are the optional extra ``focusnav[sweep]``; they are imported
only when a sweep runs or results are read.
"""

from focusnav.sweep._run import EpisodeFn, SweepSummary, execute_episode, run_sweep
from focusnav.sweep._spec import (
    DEFAULT_EPISODE_FN,
    Episode,
    SweepSpec,
    episode_key,
    load_sweep_file,
    parse_param_values,
    parse_seeds,
    parse_set,
)
from focusnav.sweep._store import RESULTS_NAME, ResultStore, load_results

__all__ = [
    "DEFAULT_EPISODE_FN",
    "RESULTS_NAME",
    "Episode",
    "EpisodeFn",
    "ResultStore",
    "SweepSpec",
    "SweepSummary",
    "episode_key",
    "execute_episode",
    "load_results",
    "load_sweep_file",
    "parse_param_values",
    "parse_seeds",
    "parse_set",
    "run_sweep",
]
