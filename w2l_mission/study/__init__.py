"""The study (docs/DESIGN.md, "The environments of the study" and "Metrics"): many runs of each planner
configuration in each environment.

`spec` (what runs: environments, configurations, runs, seed; the tasks and their seeds), `executors` (where:
this process, a process pool, a Dask cluster), `store` (study.json and results.jsonl, read back on --resume),
`summary` (the summary files and figures), `runner` (the study as a whole, and the replay of one run).
"""

from w2l_mission.study.executors import connect_dask, default_jobs, execute, warm_up
from w2l_mission.study.runner import StudyOptions, replay, run_study
from w2l_mission.study.spec import (
    DEFAULT_CONFIGS, DEFAULT_ENVS, DEFAULT_RUNS, StudySpec, Task, make_spec, make_tasks, replay_command, run_seed,
    study_params,
)
from w2l_mission.study.store import (
    MANIFEST_NAME, RESULTS_NAME, TIMING_FIELDS, ResultsWriter, read_results, record_summary, spec_from_manifest,
    without_timing,
)
from w2l_mission.study.summary import StudyResult, summary_markdown, write_summary

__all__ = ["StudySpec", "StudyResult", "StudyOptions", "Task", "make_spec", "run_seed", "make_tasks",
           "study_params", "execute", "record_summary", "without_timing", "read_results", "ResultsWriter",
           "run_study", "replay", "replay_command", "connect_dask", "default_jobs", "warm_up", "spec_from_manifest",
           "summary_markdown", "write_summary", "DEFAULT_ENVS", "DEFAULT_CONFIGS", "DEFAULT_RUNS", "RESULTS_NAME",
           "MANIFEST_NAME", "TIMING_FIELDS"]
