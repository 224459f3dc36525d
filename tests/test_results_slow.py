"""The published study (docs/RESULTS.md) reproduces exactly: every run is seeded, so rerunning the study
gives the same results, and docs/figures/summary.csv must match it in everything but the timings.

Slow (about 2.5 minutes on 2 cores): `python -m pytest -m slow`.
"""

import csv
from pathlib import Path

import pytest

from w2l_mission.sim.study import make_spec, run_study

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
    run_study(spec, tmp_path / "study", progress=False, figures=False, log=lambda _: None)
    assert rows(tmp_path / "study" / "summary.csv") == published
    # The product's CC-POMCP bounds the whole mission: its mean cumulative collision is within the budget in every
    # environment, and in TUNNEL (9.8 %, docs/RESULTS.md) under the paper's configuration, which exceeds it.
    collision = {key: float(row["collision_pct_mean"]) for key, row in published.items()}
    for env in ("training", "training-nolanes", "tunnel", "stt"):
        assert collision[(env, "cc-pomcp")] <= 10.0
    assert collision[("tunnel", "cc-pomcp")] < collision[("tunnel", "cc-pomcp-paper")]
