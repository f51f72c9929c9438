"""Sweeps over metaii experiments from Python: shards run locally or as Ray tasks, merged into one table.

The spec is the TOML of ``metaii sweep`` (docs/sweeps.md). A point's result does not depend on the shard, the
thread count or the executor, so ``run(spec, out, executor="ray", shards=8)`` gives the same table as
``metaii sweep SPEC --out DIR`` (timings aside). Results are chunk files under ``out``, written atomically; a
shard that was killed continues with ``resume=True``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Dict, List, Optional, Union

import numpy as np

from . import _native

__all__ = ["Table", "run", "run_shard", "merge", "table"]

PathLike = Union[str, "os.PathLike[str]"]


def _spec_text(spec: Any) -> tuple:
    """A spec argument as (TOML text, name): a path to a TOML file, or the TOML text itself."""
    if isinstance(spec, os.PathLike) or (isinstance(spec, str) and "\n" not in spec and spec.endswith(".toml")):
        p = Path(spec)
        try:
            return p.read_text(), str(p)
        except OSError as e:
            raise ValueError(f"{p}: {e.strerror or e}") from None
    if isinstance(spec, str):
        return spec, "<spec text>"
    raise ValueError(f"spec: expected a TOML file's path or TOML text, got {spec!r}")


class Table:
    """A merged sweep table: ``columns`` (name to numpy array, or list of str for choices and ``error``), the
    parameter and metric names, the ``missing`` point indices, and the files written."""

    def __init__(self, columns: Dict[str, Any], missing: List[int], files: List[str], parameters: List[str], metrics: List[str]) -> None:
        self.columns = columns
        self.missing = missing
        self.files = files
        self.parameters = parameters
        self.metrics = metrics

    def __len__(self) -> int:
        return len(self.columns["index"])

    def __getitem__(self, name: str) -> Any:
        return self.columns[name]

    def to_pandas(self):
        """The table as a pandas DataFrame (pandas is optional)."""
        import pandas as pd

        return pd.DataFrame(self.columns)

    def __repr__(self) -> str:
        return f"<sweep Table: {len(self)} rows, parameters {self.parameters}, metrics {self.metrics}, {len(self.missing)} missing>"


def run_shard(spec: Any, out: PathLike, shard: int = 0, shards: int = 1, *, threads: int = 1, resume: bool = False) -> Dict[str, Any]:
    """Run shard ``shard`` of ``shards`` into ``out`` (what ``metaii sweep SPEC --out OUT --shard k/n`` does);
    returns the shard report. ``threads`` worker threads (0: every core)."""
    text, name = _spec_text(spec)
    return json.loads(_native.sweep_shard(text, name, os.fspath(out), int(shard), int(shards), int(threads), bool(resume)))


def merge(out: PathLike, *, allow_missing: bool = False) -> Dict[str, Any]:
    """Merge the shards of ``out`` into ``sweep.parquet`` and ``sweep.csv`` (``metaii sweep merge``)."""
    return json.loads(_native.sweep_merge(os.fspath(out), bool(allow_missing)))


def table(out: PathLike) -> Table:
    """Read the rows of a sweep folder's shards as a :class:`Table` (no file written)."""
    cols, missing = _native.sweep_table(os.fspath(out))
    manifest = json.loads((Path(out) / "sweep.json").read_text())
    return Table(cols, list(missing), [], list(manifest["columns"]), list(manifest["metrics"]))


def _ray_shard(text: str, name: str, out: str, k: int, n: int, threads: int, resume: bool) -> str:
    from metaii import _native as native

    return native.sweep_shard(text, name, out, k, n, threads, resume)


def run(
    spec: Any,
    out: PathLike,
    *,
    executor: str = "local",
    shards: Optional[int] = None,
    threads: int = 1,
    resume: bool = False,
    allow_missing: bool = False,
) -> Table:
    """Run every shard of a sweep and merge them; returns the merged table.

    ``executor``: ``"local"`` runs the shards one after another in this process (``threads`` each, 0: every
    core); ``"ray"`` maps them to Ray tasks (``num_cpus=threads`` each, at least 1) on the running Ray
    cluster, or on a local one started with ``ray.init()`` if none is. Ctrl-C stops a local shard before its
    next chunk; ``resume=True`` continues it. ``shards`` defaults to 1 locally and to the cluster's
    CPUs divided by ``threads`` on Ray.
    """
    text, name = _spec_text(spec)
    out = os.fspath(out)
    if executor not in ("local", "ray"):
        raise ValueError(f"executor: expected local or ray, got {executor!r}")
    if threads < 0 or (shards is not None and shards < 1):
        raise ValueError("shards/threads: expected shards >= 1 and threads >= 0")
    if executor == "local":
        n = shards or 1
        for k in range(n):
            _native.sweep_shard(text, name, out, k, n, int(threads), bool(resume))
    else:
        try:
            import ray
        except ImportError:
            raise ImportError("executor='ray' needs Ray: pip install ray") from None
        if not ray.is_initialized():
            ray.init()
        per = max(1, threads)  # a Ray task reserves whole CPUs: threads=0 means one
        n = shards or max(1, int(ray.cluster_resources().get("CPU", 1)) // per)
        # Check the spec and write the folder's manifest here, so a bad spec fails once, before any task.
        _native.sweep_prepare(text, name, out)
        task = ray.remote(num_cpus=per)(_ray_shard)
        ray.get([task.remote(text, name, out, k, n, per, bool(resume)) for k in range(n)])
    r = merge(out, allow_missing=allow_missing)
    t = table(out)
    t.files = list(r["files"])
    return t
