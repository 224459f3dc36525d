"""The study's definition: which environments, planner configurations, runs and seed, and the tasks (one
run each) it makes of them.

Reproducibility: the seed of a run is a pure function of (study seed, environment, configuration, run index)
through numpy's SeedSequence, with names hashed by zlib.crc32 (stable across processes and Python versions,
unlike hash()). A run is independent of which process runs it and in what order, so a local study, a resumed
one and one on a Dask cluster write the same lines (up to the timing fields), and any run can be replayed on
its own with `w2l run ENV --planner P --seed SEED` (see `replay_command`).
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from w2l_mission.errors import W2LError, check_whole, input_error
from w2l_mission.params import OPTIMAL, PlannerConfig, PlannerParams
from w2l_mission.sim.configs import CONFIGS, STUDY_CONFIGS, get_config

# The paper's study: its ENV-STT is the St. Thomas map in the paper's cell model, the bundled mission stt-paper.
# An environment is a bundled mission by its own name, run in its own model: `stt` is the product's mission,
# planned in metres.
DEFAULT_ENVS = ("training", "training-nolanes", "tunnel", "stt-paper")
DEFAULT_CONFIGS = STUDY_CONFIGS
DEFAULT_RUNS = 100

# The fixed schedules a study flies (study.schedules): no search of their own, so not runnable by `w2l run`;
# both are planned under CC-POMCP's budget, with the mission's CC-POMCP parameters.
SCHEDULE_CONFIGS = {
    "optimal": PlannerConfig("optimal", "cc-pomcp", description="the optimal fixed schedule within CC-POMCP's "
                             "budget (plan/optimal.py), flown as a fixed schedule", kind=OPTIMAL),
    "replan": PlannerConfig("replan", "cc-pomcp", description="the re-planning baseline: the optimal fixed "
                            "schedule solved again after every fix with the budget left (plan/replan.py)",
                            kind=OPTIMAL),
}
# The product's study, the default where every environment is a mission in the metric model: the online
# planner, the fixed schedule it is measured against, the re-planning baseline and the static policies.
PRODUCT_CONFIGS = ("cc-pomcp", "cc-pomcp-priced", "optimal", "replan", "m1", "m2", "m3")


def study_config(name: str) -> PlannerConfig:
    """A configuration the study runs: a runnable one of the registry, or a fixed schedule of its own."""
    if name in SCHEDULE_CONFIGS:
        return SCHEDULE_CONFIGS[name]
    try:
        return get_config(name, "--planners")
    except W2LError:
        raise input_error("--planners", None, f"unknown planner configuration {name!r}; choose from "
                                              f"{', '.join([*CONFIGS, *SCHEDULE_CONFIGS])}") from None


def default_configs(envs: Iterable[str]) -> tuple[str, ...]:
    """The paper's configurations, or the product's where every environment is a metric-model mission."""
    from w2l_mission.config import load_mission
    from w2l_mission.scenario import builtin_mission_path

    metric = all(load_mission(builtin_mission_path(env)).navigation.model == "metric" for env in envs)
    return PRODUCT_CONFIGS if metric else DEFAULT_CONFIGS


@dataclass(frozen=True)
class StudySpec:
    """What a study runs. `simulations`/`particles` override every configuration's (None = keep)."""

    envs: tuple[str, ...] = DEFAULT_ENVS
    configs: tuple[str, ...] = DEFAULT_CONFIGS
    runs: int = DEFAULT_RUNS
    seed: int = 0
    simulations: int | None = None
    particles: int | None = None

    def definition(self) -> dict:
        """The JSON-able definition stored in study.json and compared on resume."""
        return {"envs": list(self.envs), "configs": {c: study_config(c).to_json() for c in self.configs},
                "runs": self.runs, "seed": self.seed,
                "overrides": {"simulations": self.simulations, "particles": self.particles}}


def make_spec(envs: Iterable[str] | None = None, configs: Iterable[str] | None = None, runs: int = DEFAULT_RUNS,
              seed: int = 0, simulations: int | None = None, particles: int | None = None) -> StudySpec:
    """A checked `StudySpec`: known environments and configurations, no duplicates, runs >= 1."""
    from w2l_mission.scenario import BUILTIN_MISSIONS

    envs = tuple(DEFAULT_ENVS if envs is None else envs)
    if not envs:
        raise input_error("--envs", None, "give at least one environment")
    for env in envs:
        if env not in BUILTIN_MISSIONS:
            raise input_error("--envs", None, f"unknown environment {env!r}; choose from {', '.join(BUILTIN_MISSIONS)}")
    configs = tuple(default_configs(envs) if configs is None else configs)
    if not configs:
        raise input_error("--planners", None, "give at least one planner configuration")
    for name in configs:
        study_config(name)
    for option, values in (("--envs", envs), ("--planners", configs)):
        repeated = sorted({v for v in values if values.count(v) > 1})
        if repeated:
            raise input_error(option, None, f"{', '.join(repeated)} given more than once")
    return StudySpec(envs=envs, configs=configs, runs=check_whole(runs, "--runs", 1), seed=check_whole(seed, "--seed", 0),
                     simulations=None if simulations is None else check_whole(simulations, "--simulations", 1),
                     particles=None if particles is None else check_whole(particles, "--particles", 1))


def run_seed(seed: int, env: str, config: str, run: int) -> int:
    """The seed of one run: a 63-bit int (what `w2l run --seed` takes) from (seed, env, config, run)."""
    entropy = [int(seed), zlib.crc32(env.encode("utf-8")), zlib.crc32(config.encode("utf-8")), int(run)]
    hi, lo = np.random.SeedSequence(entropy).generate_state(2, np.uint32)
    return ((int(hi) << 32) | int(lo)) >> 1


# The fixed-schedule rows fly the online planner's seeds: the same vehicle noise run for run (common random
# numbers), so that the rows differ by their policies.
SEED_OF_SCHEDULES = "cc-pomcp"


def task_seed(seed: int, env: str, config: str, run: int) -> int:
    """The seed of a study's run: `run_seed`, with a fixed schedule's row on CC-POMCP's seeds."""
    return run_seed(seed, env, SEED_OF_SCHEDULES if config in SCHEDULE_CONFIGS else config, run)


@dataclass(frozen=True)
class Task:
    env: str
    config: str
    run: int
    seed: int
    planner: str
    params: PlannerParams
    schedule_seed: int = 0     # a fixed schedule's (SCHEDULE_CONFIGS): the seed its optimum is planned with

    @property
    def key(self) -> tuple[str, str, int]:
        return self.env, self.config, self.run


def study_params(spec: StudySpec, scenarios: dict) -> dict[tuple[str, str], PlannerParams]:
    """The parameters of every (env, config): the mission's for the base planner, the configuration's
    overrides, then the study's (checked, so a bad value stops the study before any run)."""
    def params(env: str, name: str) -> PlannerParams:
        config = study_config(name)
        mission_params = dict(getattr(scenarios[env], "planners", None) or {})
        return config.params(mission_params.get(config.planner), simulations=spec.simulations,
                             particles=spec.particles)

    return {(env, name): params(env, name) for env in spec.envs for name in spec.configs}


def schedule_seed(seed: int, env: str) -> int:
    """The seed the study's optimal fixed schedule of `env` is planned with (one for both schedule rows, so
    the re-planning baseline starts from the schedule the optimal row flies)."""
    return run_seed(seed, env, "optimal schedule", 0)


def make_tasks(spec: StudySpec, params: dict[tuple[str, str], PlannerParams]) -> list[Task]:
    """Every run of the study, interleaved by run index so that a partial study covers every cell evenly
    and the progress bar's estimate is representative from the start."""
    return [Task(env, name, run, task_seed(spec.seed, env, name, run), study_config(name).planner, params[(env, name)],
                 schedule_seed(spec.seed, env))
            for run in range(spec.runs) for env in spec.envs for name in spec.configs]


def replay_command(line: dict, spec: StudySpec, folder="OUTDIR") -> str:
    """A shell command that replays the run of a results line on its own, giving the same record (a fixed
    schedule's row replays with `study.replay`, which plans the schedule first; a CC-POMCP that may allocate
    its budget by it is given the study's seed of that schedule)."""
    config = line["config"]
    if config in SCHEDULE_CONFIGS:
        return (f"python -c \"from w2l_mission.study import replay; print(replay('{folder}', '{line['env']}', "
                f"'{line['config']}', {line['run']}).outcome)\"")
    extra = "".join(f" --{k} {v}" for k, v in (("simulations", spec.simulations), ("particles", spec.particles))
                    if v is not None)
    if study_config(config).planner == "cc-pomcp":
        extra += f" --reference-seed {schedule_seed(spec.seed, line['env'])}"
    return f"w2l run {line['env']} --planner {line['config']} --seed {line['seed']}{extra}"
