"""A parent for the kill -9 trials of test_kill.py: it imports everything `rehab-studio run` needs
once, then forks one session per request; the child runs `studio.cli.main(argv)`, exactly what the
command runs (template, build, recorder, loop). A trial then costs the session's own start-up
(~0.4 s idle: build 0.15 s, the recorder process ready 0.2 s), not the interpreter's and the
imports' (~1.3 s more).

    python _run_server.py        requests on stdin, one a line; answers on stdout
      run ARGV_JSON  -> "pid N"       a session process, its output to /dev/null
      reap N         -> "exit CODE"   waits for it (-9 after a kill -9)
"""
import json
import os
import sys

import lfd.demonstrations  # noqa: F401  (the recording's unit check)
import studio.cli
import studio.commands.run  # noqa: F401  (and what a run imports: the session runtime, recording, templates)
import studio.session.runtime  # noqa: F401
import tasks.templates


def _child(argv: list[str]) -> None:
    devnull = os.open(os.devnull, os.O_RDWR)
    for fd in (0, 1, 2):
        os.dup2(devnull, fd)
    code = 1
    try:
        code = studio.cli.main(argv)
    finally:
        os._exit(code or 0)


def _warm_up() -> None:
    """One build, so that what loads on first use (lazy imports, MuJoCo's and pinocchio's first
    models) is loaded here once, not in every trial."""
    import studio.session

    studio.session.build(tasks.templates.make("bar_lift")).close()


def main() -> None:
    _warm_up()
    for line in sys.stdin:
        request, _, argument = line.strip().partition(" ")
        if request == "run":
            pid = os.fork()
            if pid == 0:
                _child(json.loads(argument))
            print(f"pid {pid}", flush=True)
        elif request == "reap":
            _, status = os.waitpid(int(argument), 0)
            print(f"exit {os.waitstatus_to_exitcode(status)}", flush=True)


if __name__ == "__main__":
    main()
