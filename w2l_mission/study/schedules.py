"""The fixed schedules a study flies (`spec.SCHEDULE_CONFIGS`): an environment's optimal fixed schedule, planned
on the route the study's runs fly, under CC-POMCP's budget, and the re-planning baseline that starts from it.

The optimum is planned once per process and environment (a few seconds on St. Thomas) from the study's seed,
so every worker, a resumed study and a replay fly the same schedule; the study records it in study.json.
"""

from __future__ import annotations

from w2l_mission.errors import NoSchedule
from w2l_mission.plan.allocation import mission_optimum, run_allocated
from w2l_mission.plan.optimal import Optimum
from w2l_mission.plan.replan import ReplanPolicy
from w2l_mission.problems.auv.policies import SchedulePolicy
from w2l_mission.sim.run import run_scenario


def planned(env: str, scenario, params, seed: int) -> tuple[object, Optimum]:
    """(the model, the optimal fixed schedule) of `env` for `params` (CC-POMCP's), planned with `seed`, once
    per process (`plan.allocation.mission_optimum`); a NoSchedule where no schedule certifies within the budget
    (a fixed schedule's row has nothing to fly; an allocating CC-POMCP re-plans its reference from the leg
    risks all the same, `run_allocated_task`)."""
    auv, optimum = mission_optimum(scenario, params, seed)
    if optimum.schedule is None:
        raise NoSchedule(f"{env}: no fixed schedule certifies within the budget c_hat = "
                         f"{params.search.c_hat:g}; leave optimal and replan out of --planners", "--planners")
    return auv, optimum


def schedule_json(optimum: Optimum, seed: int) -> dict:
    """What study.json records of an environment's optimal fixed schedule."""
    cert = optimum.certified
    return {"seed": int(seed), "fixes": optimum.fixes, "schedule": optimum.schedule, "verdict": cert.verdict,
            "p_fail": cert.risk.p_fail, "p_fail_ci95": list(cert.risk.p_fail_ci95), "runs": cert.risk.runs}


def run_allocated_task(task, scenario, keep_particles: bool = False):
    """One run of CC-POMCP with its budget allocated by the environment's optimal fixed schedule, the one the
    study's schedule rows fly."""
    auv, optimum = mission_optimum(scenario, task.params, task.schedule_seed)
    return run_allocated(scenario, auv, optimum, task.planner, task.params, seed=task.seed,
                         keep_particles=keep_particles)


def run_schedule(task, scenario, keep_particles: bool = False):
    """One run of a fixed-schedule task: the optimal schedule flown as it is, or re-planned after every fix."""
    auv, optimum = planned(task.env, scenario, task.params, task.schedule_seed)
    if task.config == "optimal":
        policy = SchedulePolicy(optimum.schedule)
    else:
        policy = ReplanPolicy(optimum.legs, optimum.schedule, float(task.params.search.c_hat))
    return run_scenario(scenario, task.planner, seed=task.seed, params=task.params, keep_particles=keep_particles,
                        auv=auv, policy=policy)
