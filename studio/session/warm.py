"""Compile the session's kernels into numba's disk cache: `python -m studio.session.warm`.

`scripts/setup` runs it once, so that a fresh install's first session (a Preview in the editor,
`rehab-studio run`) loads compiled kernels in a second instead of compiling them for half a
minute or more. Every kernel is compiled where its object is built; a short run of every
template, alone and with the therapist, builds them all."""
from __future__ import annotations

import time


def main() -> None:
    from tasks import templates

    from .runtime import build

    started = time.perf_counter()
    for name in templates.names():
        for mode in ("practice", "demonstrate"):
            session = build(templates.make(name), mode=mode)
            try:
                session.run(0.05)
            finally:
                session.close()
    print(f"session kernels compiled and cached ({time.perf_counter() - started:.0f} s)")


if __name__ == "__main__":
    main()
