"""Executors, the chunk store and the resumable task runner: the same sweep on this process,
a local process pool and a real in-process Dask cluster gives identical results; finished
chunks are never recomputed; carried-over sweeps resume from the last saved state."""

from __future__ import annotations

import numpy as np
import pytest

import geardyn as g
from geardyn.analysis.poincare import RecordSettings
from geardyn.errors import ConfigError, IntegrationError, NumericalError
from geardyn.io.config import loads_config
from geardyn.studies.diagram import (
    SweepPlan,
    decode_points,
    encode_points,
    parameter,
    run_sweep,
)
from geardyn.sweeps.executor import (
    DaskExecutor,
    ProcessExecutor,
    SerialExecutor,
    make_executor,
    portable_error,
)
from geardyn.sweeps.runner import MemoryStore, Task, run_tasks
from geardyn.sweeps.store import ChunkStore

SETTINGS = RecordSettings(transient=120, record=40)


def oscillator(zeta: float = 0.05, f0: float = 0.2, f1: float = 0.2) -> g.System:
    return g.System(
        mass=[[1.0]], damping=[[2.0 * zeta]], stiffness=[[0.0]],
        backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0, half_gap=1.0)],
        forcing=[g.Forcing(0, cos=f0, dof=1), g.Forcing(1, cos=f1, dof=1)],
    )


def plans() -> list[SweepPlan]:
    spec = parameter(oscillator(), "omega")
    values = tuple(np.linspace(0.44, 0.54, 6))
    return [SweepPlan(spec, values, mode="fresh", runs=2, values_per_chunk=2,
                      settings=SETTINGS),
            SweepPlan(spec, values, mode="up", runs=2, settings=SETTINGS)]


def same(a, b) -> None:
    assert len(a.points) == len(b.points)
    for p, q in zip(a.points, b.points, strict=True):
        assert (p.index, p.run, p.value, p.W) == (q.index, q.run, q.value, q.W)
        for name in ("q", "dq", "x_final", "v_final"):
            assert np.array_equal(getattr(p, name), getattr(q, name)), name
        assert p.motion == q.motion  # every field, floats bit for bit


class CountingExecutor(SerialExecutor):
    def __init__(self) -> None:
        self.submitted: list[str] = []

    def submit(self, fn, task, key=None):
        self.submitted.append(key)
        return super().submit(fn, task, key)


# ---- identical on every executor --------------------------------------------------------------


def test_process_pool_and_dask_cluster_give_identical_results():
    from distributed import Client, LocalCluster

    reference = [run_sweep(p, executor=SerialExecutor()) for p in plans()]
    pool = ProcessExecutor(2)
    try:
        for plan, ref in zip(plans(), reference, strict=True):
            same(run_sweep(plan, executor=pool), ref)
    finally:
        pool.close()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        dask = make_executor(client=client)
        assert isinstance(dask, DaskExecutor) and dask.workers == 2
        for plan, ref in zip(plans(), reference, strict=True):
            same(run_sweep(plan, executor=dask), ref)


def test_chunking_does_not_change_results():
    spec = parameter(oscillator(), "omega")
    values = tuple(np.linspace(0.44, 0.54, 5))
    a = run_sweep(SweepPlan(spec, values, runs=2, values_per_chunk=1, settings=SETTINGS))
    b = run_sweep(SweepPlan(spec, values, runs=2, values_per_chunk=3, settings=SETTINGS))
    same(a, b)


# ---- store and resume --------------------------------------------------------------------------


def test_chunk_store_round_trip_and_foreign_chunks(tmp_path):
    store = ChunkStore(tmp_path, "ab" * 32)
    arrays = {"x": np.array([0.1, np.pi, -1e-300]), "k": np.arange(3)}
    store.save("v00001-00002", arrays, {"note": "é", "value": 0.1})
    back, meta = store.load("v00001-00002")
    assert np.array_equal(back["x"], arrays["x"]) and back["k"].dtype == np.int64
    assert meta["note"] == "é" and meta["fingerprint"] == "ab" * 32
    assert store.keys() == ["v00001-00002"] and store.has("v00001-00002")
    (tmp_path / "chunks" / ".x.npz.123.tmp").write_bytes(b"partial")  # an interrupted write
    other = ChunkStore(tmp_path, "cd" * 32)  # another sweep in the same folder (--force)
    assert other.keys() == [] and not other.has("v00001-00002")
    assert sorted(p.name for p in (tmp_path / "chunks").iterdir()) == []
    with pytest.raises(KeyError):
        other.load("v00001-00002")
    with pytest.raises(ValueError):
        other.path("../evil")


def test_finished_chunks_are_not_recomputed(tmp_path):
    plan = plans()[0]
    store = ChunkStore(tmp_path, "00" * 32)
    first = CountingExecutor()
    ref = run_sweep(plan, executor=first, store=store)
    assert len(first.submitted) == plan.n_chunks() == 3
    # lose one chunk (as if killed before it finished), corrupt another
    keys = store.keys()
    store.path(keys[1]).unlink()
    store.path(keys[2]).write_bytes(b"not an npz")
    again = CountingExecutor()
    seen: list[tuple[str, bool]] = []
    res = run_sweep(plan, executor=again, store=store, on_chunk=lambda k, c: seen.append((k, c)))
    assert sorted(again.submitted) == sorted(keys[1:])
    assert sorted(seen) == sorted([(keys[0], False), (keys[1], True), (keys[2], True)])
    same(res, ref)


def test_up_sweep_resumes_from_the_last_saved_state(tmp_path):
    plan = plans()[1]
    store = ChunkStore(tmp_path, "11" * 32)
    ref = run_sweep(plan, executor=SerialExecutor(), store=store)
    order = plan.chain_order()
    # run 0 stopped after its third value, run 1 after its first
    lost = [f"r000-v{i:05d}" for i in order[3:]] + [f"r001-v{i:05d}" for i in order[1:]]
    for key in lost:
        store.path(key).unlink()
    again = CountingExecutor()
    res = run_sweep(plan, executor=again, store=store)
    assert sorted(again.submitted) == sorted(lost)
    same(res, ref)
    # each chain value starts where the previous one ended
    by = {(p.run, p.index): p for p in res.points}
    for r in range(2):
        for a, b in zip(order, order[1:], strict=False):
            assert by[(r, b)].W > by[(r, a)].W


def test_memory_store_encodes_like_the_disk_store(tmp_path):
    plan = plans()[0]
    mem = run_sweep(plan, store=MemoryStore())
    disk = run_sweep(plan, store=ChunkStore(tmp_path, "22" * 32))
    same(mem, disk)
    arrays, meta = encode_points(mem.points[:2])
    back = decode_points(arrays, meta)
    assert back[0].motion == mem.points[0].motion


# ---- failures ----------------------------------------------------------------------------------


def test_worker_errors_arrive_as_numerical_errors_and_finished_chunks_are_kept(tmp_path):
    problem = loads_config("""
[system]
mass = [[1.0]]
damping = [[0.1]]
stiffness = [[0.0]]
[[system.backlash]]
coordinate = [1.0]
load = [1.0]
half_gap = 1.0
[[system.forcing]]
dof = 1
harmonic = 1
cos = 0.2
""")
    # negative damping blows up; IntegrationError does not unpickle, so it must be replaced
    err = IntegrationError("blew up", time=1.0, where="here")
    stand_in = portable_error(err)
    assert isinstance(stand_in, NumericalError) and "blew up" in str(stand_in)
    plan = SweepPlan(parameter(problem, "system.damping[1][1]", omega=0.5), (0.1, -1.0),
                     values_per_chunk=1, settings=RecordSettings(transient=200, record=10))
    store = ChunkStore(tmp_path, "33" * 32)
    pool = ProcessExecutor(2)
    try:
        with pytest.raises(NumericalError, match="blew up"):
            run_sweep(plan, executor=pool, store=store)
    finally:
        pool.close()
    assert store.keys() == ["v00000-00000"]


def test_executor_options_are_validated():
    with pytest.raises(ConfigError):
        make_executor(jobs=0)
    with pytest.raises(ConfigError):
        make_executor(scheduler="localhost")
    with pytest.raises(ConfigError):
        make_executor(jobs=2, scheduler="tcp://x:1", client=object())
    assert isinstance(make_executor(jobs=1), SerialExecutor)


def test_run_tasks_with_successors_and_plain_functions():
    # a chain 0 -> 1 -> 2 of doubling values, on the in-memory store
    def successors(task, result):
        n = int(task.key[1:])
        return [Task(f"t{n + 1}", result)] if n < 2 else []

    def encode(v):
        return {"v": np.array([v])}, {}

    def decode(arrays, meta):
        return float(arrays["v"][0])

    out = run_tasks([Task("t0", 1.0)], _double, executor=SerialExecutor(), store=MemoryStore(),
                    encode=encode, decode=decode, successors=successors)
    assert out == {"t0": 2.0, "t1": 4.0, "t2": 8.0}


def _double(x: float) -> float:
    return 2.0 * x
