from w2l_mission.cli import main

raise SystemExit(main())
