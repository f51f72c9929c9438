import os
from typing import Any, Dict, List, Literal, Optional, Union

PathLike = Union[str, os.PathLike[str]]

class Table:
    columns: Dict[str, Any]
    missing: List[int]
    files: List[str]
    parameters: List[str]
    metrics: List[str]
    def __len__(self) -> int: ...
    def __getitem__(self, name: str) -> Any: ...
    def to_pandas(self) -> Any: ...

def run_shard(spec: Any, out: PathLike, shard: int = 0, shards: int = 1, *, threads: int = 1, resume: bool = False) -> Dict[str, Any]: ...
def merge(out: PathLike, *, allow_missing: bool = False) -> Dict[str, Any]: ...
def table(out: PathLike) -> Table: ...
def run(
    spec: Any,
    out: PathLike,
    *,
    executor: Literal["local", "ray"] = "local",
    shards: Optional[int] = None,
    threads: int = 1,
    resume: bool = False,
    allow_missing: bool = False,
) -> Table: ...
