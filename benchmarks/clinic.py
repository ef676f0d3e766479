"""Speed of the clinic store and the interaction library, on SQLite and on PostgreSQL 15.

- search: the 5 most similar interactions among 100,000 stored library demonstrations (25,000
  entries, all of the same task: the worst case, the whole library is the candidate set); cold =
  the first query of a process (loads the index from the database), warm = median of later
  queries (each tops the index up from the database, then NearestNeighbors);
- import: a library entry (a 10-minute session's bundle) verified and written as an lfd model file;
- publish: a 10-minute, 1 kHz session (already indexed) published as a signed bundle into the library.
Also printed: indexing that session (`sessions add`: decoding its MCAP through studio.recording).
Prints milliseconds. Needs PostgreSQL installed (Debian `postgresql`) for the PostgreSQL rows.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

# benchmarks/lfd.py would shadow the lfd package: drop this script's folder from the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402
from argon2 import PasswordHasher  # noqa: E402
from sqlalchemy import insert  # noqa: E402

import lfd  # noqa: E402
from studio.clinic import access, bundles, features, library, records, store as clinic_store  # noqa: E402
from studio.clinic.models import LibraryDemonstration, LibraryEntry  # noqa: E402
from studio.clinic.testing import TemporaryPostgres, postgres_bin, write_session_folder  # noqa: E402

N_DEMOS, DEMOS_PER_ENTRY, TASK = 100_000, 4, "Reach to shelf"


def fill_library(store, rng) -> None:
    """N_DEMOS demonstration vectors in N_DEMOS / DEMOS_PER_ENTRY entries (bulk insert, not timed)."""
    sides, codes, ages = ["left", "right", "bilateral"], ["I63.9", "I61.0", "S42.2", "G81.9"], \
        ["30-39", "40-49", "50-59", "60-69", "70-79", "80-89"]
    now = clinic_store.utcnow()
    n_entries = N_DEMOS // DEMOS_PER_ENTRY
    entries, demos = [], []
    for i in range(n_entries):
        d = {"age_band": ages[i % 6], "affected_side": sides[i % 3], "diagnosis_code": codes[i % 4],
             "impairment": {"fugl_meyer_ue": float(rng.integers(5, 66))}}
        entry_id = f"{i:064x}"
        entries.append({"id": entry_id, "origin": "ed25519:benchmark", "task_hash": "0" * 64, "task_name": TASK,
                        "kind": "gmr", "descriptors": d, "head": b"", "bundle": b"", "published_at": now})
        desc = features.descriptor_features(d)
        for _ in range(DEMOS_PER_ENTRY):
            trajectory = rng.normal(0, 0.1, features.TRAJECTORY_DIM).astype(np.float32)
            demos.append({"entry_id": entry_id, "vector": features.vector_bytes(np.concatenate([desc, trajectory]))})
    with store.unit("fill") as session:
        for start in range(0, len(entries), 5000):
            session.execute(insert(LibraryEntry), entries[start:start + 5000])
        for start in range(0, len(demos), 10000):
            session.execute(insert(LibraryDemonstration), demos[start:start + 10000])


def timed(func) -> tuple[float, object]:
    start = time.perf_counter()
    result = func()
    return (time.perf_counter() - start) * 1000, result


def model_file(path: Path) -> Path:
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 0.3, (500, 3))
    data = np.column_stack([x, -40.0 * x])
    model = lfd.LearntModel(lfd.fit_gmm(data, 12, seed=0),
                            lfd.SignalMapping(tuple(f"patient.position[{i}]" for i in range(3)),
                                              tuple(f"robot.force[{i}]" for i in range(3)), ("m",) * 3 + ("N",) * 3),
                            {"n_components": 12})
    lfd.save_model(path, model)
    return path


def bench(engine: str, url: str, work: Path, big_session: Path) -> None:
    admin = clinic_store.initialise(url, "Benchmark clinic", "admin", "benchmark-password")
    store = clinic_store.ClinicStore(url)
    therapist = clinic_store.add_user(store, admin, "therapist", "therapist", "benchmark-password")
    patient = records.add_patient(store, therapist, name="Bench Mark", birth_date="1960-01-01", mrn="B-1",
                                  affected_side="left", diagnosis="I63.9", consents=("library",),
                                  impairment={"fugl_meyer_ue": 30})
    fill_library(store, np.random.default_rng(1))
    query = {"age_band": "60-69", "affected_side": "left", "diagnosis_code": "I63.9",
             "impairment": {"fugl_meyer_ue": 30.0}}
    cold, _ = timed(lambda: library.search(store, therapist, task=TASK, descriptors=query, k=5))
    warm = [timed(lambda: library.search(store, therapist, task=TASK, descriptors=query, k=5))[0] for _ in range(30)]
    index_ms, session = timed(lambda: records.add_session(store, therapist, str(big_session), patient["id"]))
    traj = [timed(lambda: library.search(store, therapist, task=session["task_hash"], patient_id=patient["id"],
                                         k=5))[0] for _ in range(10)]
    key = bundles.load_or_create_key(work / f"{engine}.pem")
    model = model_file(work / "model.json")
    publish_ms, published = timed(lambda: library.publish(store, therapist, model,
                                                          [session["id"]], library=store, key=key,
                                                          bundle_path=work / f"{engine}.bundle.zip"))
    imports = [timed(lambda: library.import_model(store, therapist, published.entry_id, work / "imported.json"))[0]
               for _ in range(5)]
    size_mb = (work / f"{engine}.bundle.zip").stat().st_size / 1e6
    print(f"{engine:<11} search 100k demos: cold {cold:8.1f} ms, warm {statistics.median(warm):6.1f} ms "
          f"(descriptors), {statistics.median(traj):6.1f} ms (descriptors + trajectory, task by hash)")
    print(f"{engine:<11} index a 10-min 1 kHz session (sessions add): {index_ms:8.1f} ms")
    print(f"{engine:<11} publish it (signed bundle {size_mb:.1f} MB, to file and library): {publish_ms:8.1f} ms")
    print(f"{engine:<11} import the entry as a model file: {statistics.median(imports):8.1f} ms (median of 5)")
    store.close()


def main() -> None:
    access._hasher = PasswordHasher(time_cost=1, memory_cost=1024, parallelism=1)  # KDF cost is not measured here
    with tempfile.TemporaryDirectory() as folder:
        work = Path(folder)
        start = time.perf_counter()
        big = write_session_folder(work / "ten-minutes", duration_s=600.0, rate_hz=1000.0)
        print(f"(setup: wrote a 10-minute 1 kHz session folder in {time.perf_counter() - start:.1f} s)")
        bench("sqlite", f"sqlite:///{work / 'clinic.db'}", work, big)
        if postgres_bin() is None:
            print("postgresql  skipped: PostgreSQL is not installed")
            return
        with TemporaryPostgres() as pg:
            bench("postgresql", pg.create_database("benchmark"), work, big)


if __name__ == "__main__":
    sys.exit(main())
