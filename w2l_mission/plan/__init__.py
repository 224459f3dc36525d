"""From a scenario to a surfacing schedule, its predicted risk and the mission files (docs/DESIGN.md,
"The schedule, its risk and the mission files")."""
