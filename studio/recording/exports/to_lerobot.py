"""LeRobot v3.0 export: the session as one episode of a dataset (pyarrow, no LeRobot install).

    OUT/meta/info.json                           codebase_version v3.0, fps, features, paths
    OUT/meta/stats.json                          min, max, mean, std, count per feature
    OUT/meta/tasks.parquet                       task (the pandas index) -> task_index
    OUT/meta/episodes/chunk-000/file-000.parquet the episode: length, tasks, data file and rows, stats
    OUT/data/chunk-000/file-000.parquet          one row per tick

Every signal is a feature of its own, named as recorded (`robot.position`), float32 as LeRobot's
training code expects, shape [size], with component names; plus LeRobot's own timestamp (s from the
episode's start), frame_index, episode_index, index and task_index. fps is the session's tick rate.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from studio.recording.exports.to_csv import component_names
from studio.recording.folder import write_private_json
from studio.recording.reading import Session

CODEBASE_VERSION = "v3.0"
CHUNK_FILE = "chunk-{chunk_index:03d}/file-{file_index:03d}"
DATA_PATH = "data/" + CHUNK_FILE + ".parquet"
EPISODES_PATH = "meta/episodes/" + CHUNK_FILE + ".parquet"
INDEX_FEATURES = ("frame_index", "episode_index", "index", "task_index")


def write(session: Session, out: Path) -> list[str]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    n = min(len(session.signal(s.name)[0]) for s in session.specs)
    t = session.time[:n]
    rate = session.metadata.get("rate_hz") or (1.0 / float(np.median(np.diff(t))) if n > 1 else 1.0)
    task = (session.task or {}).get("name") or "rehab-studio session"
    columns: dict[str, np.ndarray] = {s.name: session.signal(s.name)[1][:n].astype(np.float32) for s in session.specs}
    columns["timestamp"] = (t - t[0]).astype(np.float32)
    for name in INDEX_FEATURES:
        columns[name] = np.arange(n, dtype=np.int64) if name in ("frame_index", "index") else np.zeros(n, np.int64)
    features = {s.name: {"dtype": "float32", "shape": [s.size], "names": component_names(s)} for s in session.specs}
    features["timestamp"] = {"dtype": "float32", "shape": [1], "names": None}
    features.update({name: {"dtype": "int64", "shape": [1], "names": None} for name in INDEX_FEATURES})
    stats = {name: _stats(values) for name, values in columns.items()}

    (out / "meta").mkdir(parents=True)
    data_file = out / DATA_PATH.format(chunk_index=0, file_index=0)
    data_file.parent.mkdir(parents=True)
    pq.write_table(pa.table({name: _arrow(values) for name, values in columns.items()}), data_file)
    write_private_json(out / "meta" / "info.json", {
        "codebase_version": CODEBASE_VERSION, "robot_type": session.metadata.get("robot_type", "sia5"),
        "total_episodes": 1, "total_frames": n, "total_tasks": 1, "chunks_size": 1000,
        "data_files_size_in_mb": 100, "video_files_size_in_mb": 200, "fps": rate, "splits": {"train": "0:1"},
        "data_path": DATA_PATH, "video_path": None, "features": features,
    })
    write_private_json(out / "meta" / "stats.json", stats)
    _write_tasks(out / "meta" / "tasks.parquet", [task])
    episodes_file = out / EPISODES_PATH.format(chunk_index=0, file_index=0)
    episodes_file.parent.mkdir(parents=True)
    episode = {"episode_index": [0], "tasks": [[task]], "length": [n], "data/chunk_index": [0],
               "data/file_index": [0], "dataset_from_index": [0], "dataset_to_index": [n],
               "meta/episodes/chunk_index": [0], "meta/episodes/file_index": [0]}
    for name, s in stats.items():
        for key, value in s.items():
            episode[f"stats/{name}/{key}"] = [value]
    pq.write_table(pa.table(episode), episodes_file)
    return []


def _arrow(values: np.ndarray):
    """A scalar column for shape [1] features, else a fixed-size list column."""
    import pyarrow as pa

    if values.ndim == 1:
        return pa.array(values)
    if values.shape[1] == 1:
        return pa.array(values[:, 0])
    return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), values.shape[1])


def _stats(values: np.ndarray) -> dict:
    v = np.asarray(values, dtype=np.float64).reshape(len(values), -1)
    return {"min": v.min(0).tolist(), "max": v.max(0).tolist(), "mean": v.mean(0).tolist(),
            "std": v.std(0).tolist(), "count": [int(len(v))]}


def _write_tasks(path: Path, tasks: list[str]) -> None:
    """tasks.parquet as LeRobot writes it from pandas: the task string is the frame's index."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    pandas_meta = {"index_columns": ["task"], "column_indexes": [], "columns": [
        {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": None},
        {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None}],
        "creator": {"library": "pyarrow", "version": pa.__version__}, "pandas_version": "2.2.0"}
    table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()), "task": pa.array(tasks, pa.string())})
    pq.write_table(table.replace_schema_metadata({"pandas": json.dumps(pandas_meta)}), path)
