"""`python -m server.cli`: the `vantage` command, as robot processes and tests start it."""

from server.cli import main

raise SystemExit(main())
