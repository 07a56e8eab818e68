"""``python -m casquealer`` and the ``casquealer`` command: the command line, with Ctrl-C answered
from the first instant (before the library's modules are imported) by exit code 130 and one line."""

import os
import signal
import sys


def main() -> int:
    def early_interrupt(signum, frame):
        print("casquealer: interrupted", file=sys.stderr)
        raise SystemExit(130)

    signal.signal(signal.SIGINT, early_interrupt)
    from casquealer.cli import main as cli_main  # replaces the handler while a command runs

    code = cli_main()
    # the command is over, its results written and its status known: a Ctrl-C from here on, while
    # the interpreter shuts down, must not turn the finished run into a kill by SIGINT (status -2)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if code == 130:
        # an interrupt that reached an import (a nested code evaluation) leaves CPython's "unhandled
        # KeyboardInterrupt" flag set, and the interpreter would end by killing itself with SIGINT
        # (exit status -2) whatever this returns: end here with 130 (nothing is left to clean up)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(130)
    return code


if __name__ == "__main__":
    sys.exit(main())
