"""`python -m virgort` is the same as the `virgort` command."""

from virgort.cli.main import main

raise SystemExit(main())
