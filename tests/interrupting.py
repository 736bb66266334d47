"""Ctrl-C for real: run ``mitsuba-shade ARGS`` in a subprocess and send it SIGINT once it has done some work.

Used by the fit tests: what matters is what a user sees after pressing Ctrl-C in a terminal (the exit
status, the files left), so the command runs in its own process, not through ``main`` in this one.
"""

import os
import re
import signal
import subprocess
import sys
import threading

#: Seconds a command may take, start to interrupt and interrupt to exit, before the test gives up.
TIMEOUT = 180


def interrupt_when(args, pattern, cwd, timeout=TIMEOUT, ready=None):
    """Start the command, read its stdout until a line matches ``pattern`` (a regex), and send SIGINT then
    (or as soon as ``ready()`` is true, checked after every line); returns ``(returncode, stdout, stderr)``.

    Raises AssertionError if the command ends before the line appears (its output is in the message)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    process = subprocess.Popen([sys.executable, "-m", "mitsuba_shade.cli", *map(str, args)], cwd=cwd, env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    watchdog = threading.Timer(timeout, process.kill)
    watchdog.start()
    lines, sent = [], False
    try:
        for line in process.stdout:
            lines.append(line)
            if re.search(pattern, line) and (ready is None or ready()):
                process.send_signal(signal.SIGINT)
                sent = True
                break
        rest, err = process.communicate()
    finally:
        watchdog.cancel()
    out = "".join(lines) + rest
    assert sent, f"the command ended (status {process.returncode}) before printing {pattern!r}:\n{out}\n{err}"
    return process.returncode, out, err
