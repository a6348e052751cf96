"""The ``ventricle`` console script: one line and exit code 130/143 on a signal from the start.

Importing the command line (numpy, scipy, MuJoCo, the subcommands) takes about a second.
A Ctrl-C (SIGINT) or a SIGTERM in that time ends the command with one line on stderr and
exit code 130 or 143, as one during the command does, and nothing is written: no command
has started. Once everything is imported, :func:`softventricle.scripts.cli.main` installs
the handlers that stop a running command the same way (its atomic writers leave no file).

This module imports nothing but the standard library, so that the handlers are in place
before anything slow is loaded.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

_STOPS = {signal.SIGINT: ("interrupted", 130), signal.SIGTERM: ("terminated", 143)}


def _command() -> str:
    """``ventricle SUBCOMMAND`` as typed (just ``ventricle`` before a subcommand)."""
    sub = sys.argv[1] if len(sys.argv) > 1 and not sys.argv[1].startswith("-") else ""
    return f"ventricle {sub}".rstrip()


def _stop(signum: int, frame) -> None:
    word, code = _STOPS[signum]
    os.write(2, f"{_command()}: {word}; no file written\n".encode())
    os._exit(code)  # nothing to flush or clean up: no command has started


def stop_on_signals() -> None:
    """Make SIGINT and SIGTERM end the process at once with one line (until the CLI takes over)."""
    if threading.current_thread() is threading.main_thread():
        for signum in _STOPS:
            signal.signal(signum, _stop)


def main() -> int:
    """Entry point of the ``ventricle`` console script (see the module docstring)."""
    stop_on_signals()
    from softventricle.scripts.cli import main as cli_main

    return cli_main()


if __name__ == "__main__":
    sys.exit(main())
