"""metaii.sweep: local shards and Ray tasks give the table the CLI gives."""

import numpy as np
import pytest

import metaii

SPEC = """
experiment = "rcwa"
metrics = ["t00_power", "phase_rad"]
chunk = 5
[base]
harmonics = 25
[[axis]]
name = "shape"
values = ["square", "circle"]
[[axis]]
name = "width"
range = { from = "0nm", to = "380nm", count = 12 }
[random]
count = 2
seed = 3
[[random.draw]]
name = "height"
uniform = { low = "450nm", high = "650nm" }
"""


def same(a, b):
    assert set(a.columns) == set(b.columns)
    for k in a.columns:
        if k == "seconds":
            continue
        x, y = a[k], b[k]
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), k
        else:
            assert list(x) == list(y), k


@pytest.fixture(scope="module")
def cli_table(tmp_path_factory, cli):
    d = tmp_path_factory.mktemp("sweep")
    (d / "spec.toml").write_text(SPEC)
    cli("sweep", d / "spec.toml", "--out", d / "out", "--json")
    cli("sweep", "merge", d / "out", "--json")
    return metaii.sweep.table(d / "out"), d / "spec.toml"


def test_local_shards_equal_the_cli(tmp_path, cli_table):
    want, spec_path = cli_table
    one = metaii.sweep.run(spec_path, tmp_path / "one")
    three = metaii.sweep.run(SPEC, tmp_path / "three", shards=3, threads=2)
    same(one, want)
    same(three, want)
    assert len(want) == 48 and want.missing == [] and want["shape"][:2] == ["square", "square"]
    assert (tmp_path / "three" / "sweep.parquet").exists() and any(f.endswith("sweep.parquet") for f in three.files)


def test_the_ray_executor_equals_the_single_process_table(tmp_path, cli_table):
    ray = pytest.importorskip("ray")
    want, _ = cli_table
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        got = metaii.sweep.run(SPEC, tmp_path / "ray", executor="ray", shards=3)
    finally:
        ray.shutdown()
    same(got, want)
    assert sorted(p.name for p in (tmp_path / "ray").glob("shard-*")) == ["shard-0-of-3", "shard-1-of-3", "shard-2-of-3"]


def test_the_table_reads_into_pandas_and_the_parquet_file_matches(tmp_path, cli_table):
    pd = pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    t = metaii.sweep.run(SPEC, tmp_path / "pq")
    df = pd.read_parquet(tmp_path / "pq" / "sweep.parquet")
    assert list(df.columns) == ["index", "shape", "width", "sample", "height", "t00_power", "phase_rad", "error", "seconds"]
    assert np.array_equal(df["t00_power"].to_numpy(), t["t00_power"]) and list(df["shape"]) == t["shape"]
    assert np.array_equal(t.to_pandas()["phase_rad"].to_numpy(), t["phase_rad"])


def test_bad_specs_raise_value_error(tmp_path):
    with pytest.raises(ValueError, match="unknown parameter `colour`"):
        metaii.sweep.run(SPEC.replace('name = "shape"', 'name = "colour"'), tmp_path / "bad")
    with pytest.raises(ValueError, match="^no/such.toml: "):
        metaii.sweep.run("no/such.toml", tmp_path / "bad")
    with pytest.raises(ValueError, match="executor: expected local or ray"):
        metaii.sweep.run(SPEC, tmp_path / "bad", executor="dask")
    assert not (tmp_path / "bad").exists()


def test_ctrl_c_stops_a_shard_before_its_next_chunk_and_resume_completes_it(tmp_path, cli_table, sigint):
    import _thread
    import threading
    import time

    want, _ = cli_table
    # 48 one-point chunks at 97 orders: several seconds on any machine, so the interrupt lands mid-shard.
    slow = SPEC.replace("chunk = 5", "chunk = 1").replace("harmonics = 25", "harmonics = 97")
    full = metaii.sweep.run(slow, tmp_path / "full")
    shard = tmp_path / "cut" / "shard-0-of-1"
    threading.Timer(0.2, _thread.interrupt_main).start()
    with pytest.raises(KeyboardInterrupt):
        metaii.sweep.run_shard(slow, tmp_path / "cut")
    time.sleep(0.5)  # the worker finishes the chunk it is in, then sees the flag
    first = len(list(shard.glob("chunk-*.csv")))
    time.sleep(1.0)
    assert len(list(shard.glob("chunk-*.csv"))) == first < 48, "the shard went on after Ctrl-C"
    got = metaii.sweep.run(slow, tmp_path / "cut", resume=True)
    same(got, full)
