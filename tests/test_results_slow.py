"""The published study (docs/RESULTS.md) reproduces exactly: every run is seeded, so rerunning the study
gives the same results, and docs/figures/summary.csv must match it in everything but the timings.

Slow (about 2.5 minutes on 2 cores): `python -m pytest -m slow`.
"""

import csv
from pathlib import Path

import pytest

from w2l_mission.study import StudyOptions, make_spec, run_study

REPO = Path(__file__).resolve().parent.parent

TIMING = {"decision_ms_median", "decision_ms_p90", "run_wall_s_mean"}
PUBLISHED = REPO / "docs" / "figures" / "summary.csv"


def rows(path):
    with open(path, newline="") as handle:
        return {(r["env"], r["config"]): {k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(handle)}


@pytest.mark.slow
def test_the_published_study_reproduces(tmp_path):
    published = rows(PUBLISHED)
    configs = list(dict.fromkeys(config for _, config in published))
    spec = make_spec(configs=configs, runs=100, seed=0)
    run_study(spec, tmp_path / "study", StudyOptions(progress=False, figures=False, log=lambda _: None))
    assert rows(tmp_path / "study" / "summary.csv") == published
    # The product's CC-POMCP bounds the whole mission (issues 9 and 20): its mean cumulative collision is within
    # the budget in every environment, TUNNEL included, where the paper's configuration exceeds it; its physical
    # failure rate is under 10 %; and it surfaces less than the paper's configuration in at least two
    # environments (TRAINING, TUNNEL and the no-lanes ablation in docs/RESULTS.md).
    envs = ("training", "training-nolanes", "tunnel", "stt-paper")
    column = {name: {key: float(row[name]) for key, row in published.items()}
              for name in ("collision_pct_mean", "failure_rate", "localizations_mean")}
    for env in envs:
        key = (env, "cc-pomcp")
        assert column["collision_pct_mean"][key] <= 10.0
        assert column["failure_rate"][key] < 0.10
    collision = column["collision_pct_mean"]
    assert collision[("tunnel", "cc-pomcp")] < collision[("tunnel", "cc-pomcp-paper")]
    fewer = [env for env in envs
             if column["localizations_mean"][(env, "cc-pomcp")] < column["localizations_mean"][(env, "cc-pomcp-paper")]]
    assert len(fewer) >= 2, fewer
