"""synergy batch: plans, the local pool and a real Dask LocalCluster, faults, resuming, the report.

Every session is a very cheap solve of the bundled throwing sample (stage
"raw" only, two throws, one NMF restart: well under a second) so that the
faults can be real: one session points at a missing EMG file, one kills its
worker process with SIGKILL while its results are being written (every
time), one kills it on its first start only.
"""

from __future__ import annotations

import functools
import json
import math
import os
import signal
import subprocess
import sys

import numpy as np
import pytest
from conftest import SAMPLES

from synergy_addon.batch import SessionSpec, load_plan, read_table, run_batch, run_session
from synergy_addon.batch.local import pool_threads
from synergy_addon.batch.plan import effective_config, session_hash
from synergy_addon.batch.summary import similarity
from synergy_addon.cli import main
from synergy_addon.errors import ConfigError
from synergy_addon.pipeline import run_pipeline

THROWING = SAMPLES / "configs" / "throwing.toml"
CHEAP = {
    "solve.stages": ["raw"],
    "synergies.restarts": 1,
    "synergies.max_iterations": 100,
    "trials.windows": [[0.4, 2.0], [2.0, 3.6]],
    "trials.names": ["t1", "t2"],
    "trials.validate": [],  # the sample validates windows 1, 6 and 12; here only two exist
}
CHEAP_TOML = "\n".join(f'"{k}" = {json.dumps(v)}' for k, v in CHEAP.items())
# with a short parameter stage: its Jacobians are batched rollouts, which the rollout threads share
ROLLOUTS = {**CHEAP, "solve.stages": ["raw", "parameters"], "solve.parameter_evaluations": 24,
            "solve.parameter_iterations": 2}  # fmt: skip


SESSIONS = {
    "n2": "",
    "n3": '"synergies.n" = 3',
    "broken": '"emg.file" = "no_such_recording.c3d"',
    "crash": "",
    "flaky": "",
}


def fault_plan(folder, names=tuple(SESSIONS)) -> os.PathLike:
    """Good sessions, one with a missing EMG file, one whose worker dies always, one whose worker dies once."""
    path = folder / "plan.toml"
    body = "".join(f'\n[[session]]\nname = "{n}"\nconfig = "{THROWING}"\n{SESSIONS[n]}\n' for n in names)
    path.write_text(f"[overrides]\n{CHEAP_TOML}\n{body}")
    return path


def kill_while_writing(spec, attempt: int) -> None:
    """SIGKILL this worker right after the model is written into the temporary folder."""
    if spec.name == "crash" or (spec.name == "flaky" and attempt == 1):
        import synergy_addon.report as report

        write_model = report._write_model

        def die(*args, **kwargs):
            write_model(*args, **kwargs)
            os.kill(os.getpid(), signal.SIGKILL)

        report._write_model = die


FAULTY = functools.partial(run_session, fault=kill_while_writing)


def table(out) -> dict[str, list[dict]]:
    rows = {}
    for row in read_table(out / "batch.csv"):
        rows.setdefault(row["session"], []).append(row)
    return rows


def record(out, name: str) -> dict:
    return json.loads((out / "sessions" / name / "batch_session.json").read_text())


def check_faults(result, out, ok) -> None:
    """The good sessions finished, the table says which failed and why, no half-written folder."""
    assert sorted(result.names("ok")) == sorted(ok) and sorted(result.names("failed")) == ["broken", "crash"]
    rows = table(out)
    assert [r["status"] for r in rows["broken"]] == ["failed"]
    assert "no_such_recording.c3d" in rows["broken"][0]["error"]
    assert [r["status"] for r in rows["crash"]] == ["failed"]
    assert "died" in rows["crash"][0]["error"] and "2 starts" in rows["crash"][0]["error"]
    for name in ok:
        assert [r["dof"] for r in rows[name]] == ["shoulder_flexion_r", "elbow_flexion_r", "wrist_flexion_r"]
        assert all(r["status"] == "ok" and math.isfinite(r["r2"]) and r["stage"] == "raw" for r in rows[name])
        assert {r["n"] for r in rows[name]} == {3 if name == "n3" else 2}
    visible = sorted(p.name for p in (out / "sessions").iterdir() if not p.name.startswith("."))
    assert visible == sorted(ok)  # the crashed and the broken session left no folder
    for name in visible:
        assert {"results.json", "batch_session.json", "q.csv"} <= {
            p.name for p in (out / "sessions" / name).iterdir()
        }


def test_local_pool_faults_then_force(tmp_path):
    plan = fault_plan(tmp_path)
    out = tmp_path / "out"
    first = run_batch(plan, out, workers=2, task=FAULTY, progress=False, plots=False)
    check_faults(first, out, ["n2", "n3", "flaky"])
    assert "SIGKILL" in table(out)["crash"][0]["error"]
    assert record(out, "flaky")["attempt"] == 2  # killed once, retried once
    # 2 sessions side by side share the usable cores: 1 rollout thread each on 2 cores
    assert {record(out, n)["threads"] for n in ("n2", "n3", "flaky")} == {pool_threads(2)}
    # the batch's r^2 is the solve's own: the same config solved directly gives the same numbers
    direct = run_pipeline(effective_config(THROWING, {**CHEAP}))
    batch_r2 = {r["dof"]: r["r2"] for r in table(out)["n2"]}
    assert max(abs(batch_r2[d] - direct.r2["raw"][d]) for d in batch_r2) < 1e-12
    other = {r["dof"]: r["r2"] for r in table(out)["n3"]}
    assert max(abs(other[d] - direct.r2["raw"][d]) for d in other) > 1e-6  # negative control: N = 3 differs
    before = record(out, "n2")["started_at"]
    # --force: finished and unchanged, solved again all the same (two of the sessions, to keep it short)
    again = run_batch(
        fault_plan(tmp_path, ("n2", "crash")), out, workers=2, force=True, progress=False, plots=False
    )
    assert again.names("skipped") == [] and again.names("ok") == ["n2", "crash"]
    assert record(out, "n2")["started_at"] > before
    assert [r["r2"] for r in table(out)["n2"]] == list(batch_r2.values())


def test_dask_cluster_faults_then_resume(tmp_path):
    import cloudpickle
    from distributed import LocalCluster

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the fault hook travels to the workers
    plan, out = fault_plan(tmp_path, ("n2", "broken", "crash")), tmp_path / "out"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        first = run_batch(
            plan, out, scheduler=cluster.scheduler_address, task=FAULTY, progress=False, plots=False
        )
        check_faults(first, out, ["n2"])
        started = record(out, "n2")["started_at"]
        again = run_batch(plan, out, scheduler=cluster.scheduler_address, progress=False, plots=False)
    assert again.names("skipped") == ["n2"] and record(out, "n2")["started_at"] == started  # not solved again
    assert sorted(again.names("ok")) == ["crash", "n2"] and again.names("failed") == ["broken"]
    assert not [
        p for p in (out / "sessions").iterdir() if ".partial-" in p.name
    ]  # the killed runs' leftovers
    # the command line on the same folder: only the broken session runs again, and it says why
    assert main(["batch", str(plan), "--out", str(out), "--quiet", "--no-plots"]) == 1
    assert main(["report", "batch", str(out)]) == 0
    report = out / "report"
    assert {"r2_per_dof.png", "vaf_curves.png", "synergy_similarity.png", "synergy_similarity.csv"} <= {
        p.name for p in report.iterdir()
    }
    from goldens import ink, read_png

    for name in ("r2_per_dof.png", "vaf_curves.png", "synergy_similarity.png"):
        assert ink(read_png(report / name)) > 0.01, name  # drawn, not only written
    (pair,) = (report / "synergy_similarity.csv").read_text().splitlines()[1:]
    assert (
        pair.startswith("2,") and abs(float(pair.split(",")[3]) - 1.0) < 1e-9
    )  # n2 and crash: the same solve


def test_similarity_matches_synergies_before_comparing():
    rng = np.random.default_rng(3)
    W = rng.uniform(0, 1, (6, 3))
    other = rng.uniform(0, 1, (6, 3))
    sessions = [
        {"session": "a", "synergies": {"muscles": list("abcdef"), "W": W.tolist()}},
        {"session": "b", "synergies": {"muscles": list("abcdef"), "W": W[:, [2, 0, 1]].tolist()}},
        {"session": "c", "synergies": {"muscles": list("abcdef"), "W": other.tolist()}},
    ]
    (group,) = similarity(sessions)
    assert group["names"] == ["a", "b", "c"]
    assert group["cosine"][0, 1] == pytest.approx(1.0, abs=1e-12)  # a permutation is the same set
    assert group["cosine"][0, 2] < 0.99  # negative control: other synergies are less similar
    unmatched = np.mean(np.sum(W * W[:, [2, 0, 1]], 0) / np.linalg.norm(W, axis=0) ** 2)
    assert unmatched < 0.99  # without the matching the permuted set would look different


def write(path, text: str):
    path.write_text(text)
    return path


def test_plan_sweep_csv_and_override_checks(tmp_path):
    plan = load_plan(
        write(
            tmp_path / "p.toml",
            f"""[[session]]
name = "S1"
config = "{THROWING}"
"synergies.max_iterations" = 50

[sweep]
"synergies.n" = [2, 3]
"solve.seed" = [0, 1, 2]
""",
        )
    )
    names = [s.name for s in plan.sessions]
    assert names == [f"S1_n{n}_seed{k}" for n in (2, 3) for k in (0, 1, 2)]
    s = plan.sessions[4]
    assert (s.config.synergies.n, s.config.solve.seed, s.config.synergies.max_iterations) == (3, 1, 50)
    csv_plan = load_plan(
        write(
            tmp_path / "p.csv",
            f'name,config,synergies.n,solve.stages\nA,{THROWING},3,["raw"]\nB,{THROWING},,\n',
        )
    )
    a, b = csv_plan.sessions
    assert (a.config.synergies.n, a.config.solve.stages, b.config.synergies.n) == (3, ["raw"], 2)

    def refused(body: str) -> str:
        with pytest.raises(ConfigError) as info:
            load_plan(
                write(tmp_path / "bad.toml", f'[[session]]\nname = "S1"\nconfig = "{THROWING}"\n{body}\n')
            )
        return str(info.value)

    msg = refused('"synergies.nn" = 3')
    assert "bad.toml" in msg and "session 'S1'" in msg and "synergies.nn" in msg and "Did you mean 'n'" in msg
    assert "synergies.n" in refused('"synergies.n" = "three"') and "integer" in refused(
        '"synergies.n" = "three"'
    )
    assert "cannot exceed" in refused('"synergies.n" = 9')  # the config's own check, on the merged config
    assert "output.dir" in refused('"output.dir" = "elsewhere"')
    assert "[sweep] also varies" in refused('"solve.seed" = 1\n[sweep]\n"solve.seed" = [0, 1]')
    assert "unique" in refused(f'[[session]]\nname = "S1"\nconfig = "{THROWING}"')
    missing = load_plan(write(tmp_path / "m.toml", '[[session]]\nname = "gone"\nconfig = "nowhere.toml"\n'))
    assert missing.sessions[0].config is None and "does not exist" in missing.sessions[0].error


def test_the_hash_follows_contents_not_paths_or_times(tmp_path):
    emg = tmp_path / "emg.csv"
    emg.write_text("time,a\n0,1\n")
    config = effective_config(THROWING, {})
    config.emg.file = emg
    h = session_hash(config, {})
    os.utime(emg, (1, 1))
    assert session_hash(config, {}) == h  # touched, same bytes
    moved = tmp_path / "moved.csv"
    emg.rename(moved)
    config.emg.file = moved
    assert session_hash(config, {}) == h  # moved, same bytes
    moved.write_text("time,a\n0,2\n")
    assert session_hash(config, {}) != h  # one byte changed
    changed = effective_config(THROWING, {"synergies.n": 3})
    changed.emg.file = moved
    assert session_hash(changed, {}) != session_hash(config, {})


def test_rows_take_the_median_of_the_validation_throws():
    from types import SimpleNamespace

    from synergy_addon.batch.session import result_rows

    result = SimpleNamespace(
        r2={"raw": {"a": 0.1, "b": 0.2}, "parameters": {"a": 0.5, "b": 0.6}},
        dofs=["a", "b"],
        vaf=0.95,
        n_synergies=2,
        comparisons={},
        r2_validation={"parameters": {"a": [0.1, 0.9, 0.3], "b": [float("nan"), 0.4, 0.8]}},
    )
    rows = {(r["stage"], r["dof"]): r for r in result_rows("s", result, 1.5)}
    assert rows["parameters", "a"]["r2_validation_median"] == 0.3
    assert rows["parameters", "b"]["r2_validation_median"] == pytest.approx(0.6)  # the NaN throw left out
    assert math.isnan(rows["raw", "a"]["r2_validation_median"])  # a stage without validation: empty cell
    del result.r2_validation  # a result from before validation existed
    assert all(math.isnan(r["r2_validation_median"]) for r in result_rows("s", result, 1.5))


def test_a_session_runs_on_one_blas_thread():
    threadpoolctl = pytest.importorskip("threadpoolctl")
    from synergy_addon.batch.session import one_blas_thread

    def blas() -> dict[str, int]:
        return {
            i["filepath"]: i["num_threads"]
            for i in threadpoolctl.threadpool_info()
            if i["user_api"] == "blas"
        }

    with one_blas_thread():
        inside = blas()
    assert inside and set(inside.values()) == {1}
    assert any("scipy" in path for path in inside)  # scipy's own OpenBLAS is limited too, not only numpy's
    if (os.cpu_count() or 1) > 1:
        assert max(blas().values()) > 1  # negative control: outside a session the limit is lifted


def numbers(rec: dict) -> dict:
    return {(r["stage"], r["dof"], k): r[k] for r in rec["rows"] for k in ("r2", "vaf")}


def largest_difference(a: dict, b: dict) -> float:
    assert a.keys() == b.keys()
    return max(abs(a[k] - b[k]) for k in a)


def test_a_session_gives_the_same_numbers_on_any_number_of_rollout_threads(tmp_path, monkeypatch):
    monkeypatch.delenv("SYNERGY_THREADS", raising=False)
    config = effective_config(THROWING, ROLLOUTS)
    runs = {}
    for threads in (1, 2, 3):
        spec = SessionSpec(f"t{threads}", config, tmp_path, "h", {}, plots=False, threads=threads)
        rec = run_session(spec)
        assert rec["status"] == "ok" and rec["threads"] == threads, rec["error"]
        runs[threads] = numbers(rec)
    assert "SYNERGY_THREADS" not in os.environ  # set for the session only
    assert {k[0] for k in runs[1]} == {"raw", "parameters"}
    assert largest_difference(runs[1], runs[2]) < 1e-9 and largest_difference(runs[1], runs[3]) < 1e-9
    # negative control: the comparison sees a different solve (another seed of the parameter stage's starts)
    other = effective_config(THROWING, {**ROLLOUTS, "solve.seed": 7, "synergies.n": 3})
    rec = run_session(SessionSpec("other", other, tmp_path, "h", {}, plots=False, threads=2))
    assert largest_difference(runs[1], numbers(rec)) > 1e-9


def test_rollout_threads_are_shared_out_and_the_environment_wins(monkeypatch):
    from synergy_addon.batch.session import rollout_threads, session_threads
    from synergy_addon.errors import InputError

    monkeypatch.delenv("SYNERGY_THREADS", raising=False)
    assert (pool_threads(2, cores=2), pool_threads(1, cores=2), pool_threads(3, cores=16)) == (1, 2, 5)
    assert pool_threads(4, cores=2) == 1  # never none
    with rollout_threads(3):
        assert session_threads() == 3
        with rollout_threads(3):  # a second session in the same worker process
            pass
        assert session_threads() == 3  # still set until the last session ends
    assert "SYNERGY_THREADS" not in os.environ
    assert session_threads() <= 2  # the solver's own default: up to 2 of the usable cores
    monkeypatch.setenv("SYNERGY_THREADS", "4")
    with rollout_threads(1):
        assert session_threads() == 4  # the worker's environment wins over the batch's share
    assert os.environ["SYNERGY_THREADS"] == "4"
    monkeypatch.setenv("SYNERGY_THREADS", "two")
    with pytest.raises(InputError, match="SYNERGY_THREADS"):
        session_threads()


NEW_MODULES = """
import sys, json
from synergy_addon.batch.plan import effective_config
from synergy_addon.batch.session import SessionSpec, run_session, warm_up
if sys.argv[1] == "warm":
    warm_up()
spec = SessionSpec("m", effective_config(sys.argv[2], json.loads(sys.argv[3])), sys.argv[4], "h", {}, plots=False)
before = set(sys.modules)
rec = run_session(spec)
assert rec["status"] == "ok", rec["error"]
print(json.dumps(sorted(m for m in set(sys.modules) - before if m.split(".")[0] in ("synergy_addon", "scipy", "mujoco"))))
"""


def test_warm_up_imports_what_a_session_needs(tmp_path):
    """A pool process forked after :func:`warm_up` imports nothing more of the solver, scipy or MuJoCo."""

    def new_modules(mode: str) -> list[str]:
        done = subprocess.run(
            [sys.executable, "-c", NEW_MODULES, mode, str(THROWING), json.dumps(ROLLOUTS), str(tmp_path / mode)],
            capture_output=True, text=True, check=True, cwd=SAMPLES.parent,
        )  # fmt: skip
        return json.loads(done.stdout.splitlines()[-1])

    assert new_modules("warm") == []
    assert len(new_modules("cold")) > 50  # negative control: without the warm-up the session imports them


PAGE_FAULTS = """
import resource, numpy as np
from synergy_addon.batch.session import roomy_malloc

def faults():
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(200):
        np.ones(1 << 17).sum()  # 1 MiB, freed at once
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before

faults()
with roomy_malloc():
    inside = faults()
print(faults(), inside)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc")
def test_a_session_reuses_freed_memory_on_a_dask_worker():
    """With a Dask worker's MALLOC_TRIM_THRESHOLD_ every large array is mapped afresh, except in a session."""
    env = {**os.environ, "MALLOC_TRIM_THRESHOLD_": "65536"}
    done = subprocess.run([sys.executable, "-c", PAGE_FAULTS], capture_output=True, text=True, check=True,
                          env=env, cwd=SAMPLES.parent)  # fmt: skip
    outside, inside = map(int, done.stdout.split())
    assert outside > 200 * 200  # negative control: 256 pages faulted in per array outside the session
    assert inside < outside / 20
