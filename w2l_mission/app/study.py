"""The `w2l study` job: the planner comparison study run (or resumed) into a folder; on --resume the options
not given come from the study's own record, and given ones must match it."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from w2l_mission.study import DEFAULT_RUNS, StudyOptions, StudyResult, make_spec, run_study, spec_from_manifest


@dataclass(frozen=True)
class StudyRequest:
    """What `w2l study` is asked: what to run (None: the default, or on --resume the study's own) and how."""

    output: str | Path
    envs: list[str] | None = None
    configs: list[str] | None = None
    runs: int | None = None
    seed: int | None = None
    simulations: int | None = None
    particles: int | None = None
    options: StudyOptions = field(default_factory=StudyOptions)


@dataclass(frozen=True)
class StudyOutcome:
    result: StudyResult

    @property
    def complete(self) -> bool:
        """Every run of the study is done (an interrupted session, or one of `max_new_runs`, is not)."""
        spec = self.result.spec
        return len(self.result.lines) >= spec.runs * len(spec.envs) * len(spec.configs)


def run_study_job(request: StudyRequest) -> StudyOutcome:
    given = {"envs": request.envs, "configs": request.configs, "runs": request.runs, "seed": request.seed,
             "simulations": request.simulations, "particles": request.particles}
    stored = spec_from_manifest(request.output) if request.options.resume else None
    if stored is not None:
        base = {"envs": list(stored.envs), "configs": list(stored.configs), "runs": stored.runs,
                "seed": stored.seed, "simulations": stored.simulations, "particles": stored.particles}
        given = {k: (base[k] if v is None else v) for k, v in given.items()}
    else:
        given["runs"] = DEFAULT_RUNS if given["runs"] is None else given["runs"]
        given["seed"] = 0 if given["seed"] is None else given["seed"]
    return StudyOutcome(run_study(make_spec(**given), request.output, request.options))
