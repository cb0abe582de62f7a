"""How the tests start a command as a terminal would.

A process started in the background by a non-interactive shell (``cmd &``, as some CI launchers do)
inherits SIGINT ignored, and Python then installs no KeyboardInterrupt handler: a Ctrl-C test run
from there would test the launcher, not the tool.  A terminal's command starts with the default
disposition, so the tests' children are given it back before they exec.
"""

from __future__ import annotations

import signal


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


#: Keyword arguments of subprocess.run / Popen for a child that receives Ctrl-C as from a terminal.
AS_FROM_A_TERMINAL = {"preexec_fn": _default_sigint}
