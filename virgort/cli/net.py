"""The processes that talk Zenoh, one module each since issue 11: `virgort sim`
(`cli/sim.py`), `run` (`cli/run.py`), `cmd` (`cli/cmd.py`) and `router` (`cli/router.py`),
all run through `virgort.daemon.serve`. This module keeps the old import paths."""

from __future__ import annotations

from virgort.cli.cmd import _call_retrying as _call_retrying
from virgort.cli.cmd import _wait_idle as _wait_idle
from virgort.cli.cmd import cmd_cmd as cmd_cmd
from virgort.cli.router import cmd_router as cmd_router
from virgort.cli.run import cmd_run as cmd_run
from virgort.cli.sim import cmd_sim as cmd_sim
from virgort.daemon import STOP_SIGNALS as STOP_SIGNALS
