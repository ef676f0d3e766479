"""`python -m studio.session.warm` (run by scripts/setup) leaves every kernel a session uses in
numba's disk cache: a new process builds and runs every template without compiling anything, so
neither a fresh install's first session nor a real-time loop's first tick waits on the compiler."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

COUNT_CACHE_USE = """
import json, sys
from numba.core.registry import CPUDispatcher
from tasks import templates
import studio.session as s
for name in templates.names():
    for mode in ("practice", "demonstrate"):
        session = s.build(templates.make(name), mode=mode)
        session.run(0.05)
        session.close()
hits, compiled = 0, []
for module_name, module in list(sys.modules.items()):
    if module_name.split(".")[0] in ("haptics", "studio", "lfd"):
        for value in vars(module).values():
            if isinstance(value, CPUDispatcher):
                hits += sum(value._cache_hits.values())
                if sum(value._cache_misses.values()):
                    compiled.append(module_name + "." + value.__name__)
print(json.dumps({"hits": hits, "compiled": sorted(set(compiled))}))
"""


@pytest.mark.slow
def test_after_warming_a_new_process_loads_every_session_kernel_from_the_cache():
    warm = subprocess.run([sys.executable, "-m", "studio.session.warm"], cwd=ROOT, capture_output=True, text=True,
                          timeout=900)
    assert warm.returncode == 0, warm.stderr
    assert "session kernels compiled and cached" in warm.stdout
    run = subprocess.run([sys.executable, "-c", COUNT_CACHE_USE], cwd=ROOT, capture_output=True, text=True,
                         timeout=900)
    assert run.returncode == 0, run.stderr
    use = json.loads(run.stdout.strip().splitlines()[-1])
    assert use["compiled"] == []  # nothing compiled: every kernel came from the disk cache
    assert use["hits"] >= 20  # the chain's kernels were loaded (wrench, admittance, contact, safety, sim, humans...)
