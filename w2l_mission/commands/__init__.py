"""One module per `w2l` subcommand; see `w2l_mission.cli`."""
