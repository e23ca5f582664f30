"""Run folders under bad input and misuse (issue 9, items 12-14): damaged files, unwritable --out, two commands.

Every case must end in one line on stderr naming what is wrong and the fix, exit code 2, and no file of
the run folder changed (every file's SHA-256 compared before and after). The bad inputs are generated: each
field of config.json set to null, a wrong type, an out-of-range value or removed; the file truncated,
binary, not JSON; model.zip truncated at several lengths, garbage, incomplete; vecnormalize.pkl truncated,
garbage, of the wrong class or shape. One tiny run is trained per module and copied per case. The lock tests
start real second processes.

Each test loops over its cases and reports every failing one (one run per case would cost pytest overhead
per case and hide the overall picture).
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import io
import json
import os
import pickle
import queue
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from agent_support import N_ENVS

import safe_energy_gym.cli as sg_cli
from safe_energy_gym.agents import make_config
from safe_energy_gym.agents.config import TrainConfig
from safe_energy_gym.agents.storage import config_to_json

REPO = Path(__file__).resolve().parents[2]
#: steps of the module's one trained run (one rollout of the pendulum recipe: 256 steps x 2 envs)
FIXTURE_STEPS = 512
RESUME = ("--resume", "--timesteps", 64, "--no-progress")


# --- helpers -------------------------------------------------------------------------------------------

def _run(*argv) -> tuple[int, str, str]:
    """``safe-energy-gym ARGV`` in this process: (exit code, stdout, stderr); an exception is re-raised."""
    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        try:
            rc = sg_cli.main([str(a) for a in argv])
        except SystemExit as exc:  # argparse (--help)
            rc = exc.code
    return rc, so.getvalue(), se.getvalue()


def _snapshot(folder: Path) -> dict[str, str]:
    """relative path -> SHA-256 of every file (hidden ones too), "<dir>" for each folder."""
    snap = {}
    for p in sorted(folder.rglob("*")):
        rel = str(p.relative_to(folder))
        snap[rel] = "<dir>" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return snap


def _problem(rc, err: str, expect_in_line=()) -> str | None:
    """Why (rc, stderr) is not one error line with exit code 2 (None: it is)."""
    lines = err.strip().splitlines()
    if rc != 2:
        return f"exit code {rc}, stderr {err[-300:]!r}"
    if len(lines) != 1 or "Traceback" in err:
        return f"{len(lines)} lines on stderr: {err[-300:]!r}"
    missing = [w for w in expect_in_line if w not in lines[0]]
    if missing:
        return f"the line does not name {missing}: {lines[0]!r}"
    return None


def _check_cases(cases, run_case) -> None:
    """Run every case; fail listing each case that raised or broke the one-line/exit-2/unchanged rule."""
    failures = []
    for name, case in cases:
        try:
            why = run_case(name, case)
        except Exception as exc:  # the code under test raised instead of exiting with 2
            why = f"raised {type(exc).__name__}: {' '.join(str(exc).split())[:200]}"
        if why:
            failures.append(f"{name}: {why}")
    assert not failures, f"{len(failures)} of {len(cases)} cases failed:\n" + "\n".join(failures)


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """One tiny pendulum run (sampled filter) shared by the module; copy it before changing anything."""
    out = tmp_path_factory.mktemp("reliability") / "run"
    rc, so, se = _run("train", "--env", "pendulum", "--safety", "sampled", "--timesteps", FIXTURE_STEPS,
                      "--n-envs", N_ENVS, "--seed", 0, "--out", out, "--no-progress")
    assert rc == 0, (so, se)
    return out


@pytest.fixture
def copy_run(trained, tmp_path):
    """``copy_run(name) -> Path``: a fresh copy of the module's run."""

    def make(name: str = "run") -> Path:
        dst = tmp_path / name
        shutil.copytree(trained, dst)
        return dst

    return make


# --- generated damage ---------------------------------------------------------------------------------

_ANY_BAD = [None, "text", [], {}, [1, 2]]
#: per field: values that are the wrong type or out of range (in addition to _ANY_BAD and removal)
_BAD_VALUES = {
    "format": [2, 0, "1", True, 1.5],
    "library_version": [5, True],
    "env_id": ["CartPole-v1", "", 1],
    "constraint": ["torque", 1, True],
    "safety": ["magic", "ENERGY", 0],
    "backend": ["cvxpy", 1],
    "device": ["tpu", 1],
    "mass_range": [[2.0, 1.0], [0, 1], [-1.0, 1.0], [1.0], [1.0, 2.0, 3.0], ["a", "b"], [True, 2.0],
                   [1.0, float("inf")], [float("nan"), 1.0], 5.0],
    "timesteps": [0, -5, 1.5, "100", True],
    "n_envs": [0, -1, 2.0, True],
    "seed": [-1, 0.5, "0", False],
    "torch_threads": [0, 1.0, True],
    "normalize_obs": [1, 0, "true"],
    "normalize_reward": [1, "false"],
    "clip_obs": [0, -1.0, float("inf"), float("nan"), True, "10"],
    "checkpoint_every": [-1, 0.5, True],
    "ppo.learning_rate": [0, -1e-3, float("inf"), float("nan"), True, "3e-4"],
    "ppo.n_steps": [0, -1, 256.0, True, "256"],
    "ppo.batch_size": [0, 1, 64.5, True],
    "ppo.n_epochs": [0, 1.0, False],
    "ppo.gamma": [0, -0.5, 1.5, float("nan"), True, "0.99"],
    "ppo.gae_lambda": [-0.1, 2.0, float("inf"), True],
    "ppo.clip_range": [0, -0.2, float("inf"), "0.2"],
    "ppo.ent_coef": [-1.0, float("nan"), True],
    "ppo.vf_coef": [-0.5, float("inf"), False],
    "ppo.max_grad_norm": [0, -1.0, float("nan")],
    "ppo.net_arch": [[0], [64, -1], [64.5], "64", [True], [[64]], 64],
    "ppo.activation": ["sigmoid", "Tanh", 1],
    "ppo.log_std_init": [float("inf"), float("nan"), 100.0, True],
    "ppo.use_sde": [1, 0, "false"],
    "ppo.sde_sample_freq": [-2, 1.5, True],
}


def _good_config() -> dict:
    cfg = make_config("pendulum", safety="sampled", timesteps=FIXTURE_STEPS, n_envs=N_ENVS, seed=0)
    return config_to_json(cfg)


def _set(d: dict, key: str, value) -> dict:
    d = copy.deepcopy(d)
    *parents, last = key.split(".")
    target = d
    for p in parents:
        target = target[p]
    if value is _REMOVE:
        del target[last]
    else:
        target[last] = value
    return d


_REMOVE = object()
#: generic bad values that happen to be valid for a field
_VALID_ANYWAY = [("mass_range", [1, 2]), ("ppo.net_arch", [1, 2]), ("library_version", "text")]


def _damaged_config_cases() -> list[tuple[str, bytes, str]]:
    """(case name, config.json bytes, a word the error line must contain)."""
    good = _good_config()
    fields = [k for k in good if k != "ppo"] + [f"ppo.{k}" for k in good["ppo"]]
    assert set(fields) == set(_BAD_VALUES), "a config field without generated damage"
    cases = []
    for key in fields:
        last = key.split(".")[-1]
        for value in [_REMOVE, *_ANY_BAD, *_BAD_VALUES[key]]:
            if key == "ppo" or (key, value) in _VALID_ANYWAY:
                continue
            label = "removed" if value is _REMOVE else repr(value)
            text = json.dumps(_set(good, key, value), indent=2)  # NaN/inf become NaN/Infinity, as Python writes
            cases.append((f"{key}={label}", text.encode(), last))
    for value in [_REMOVE, *_ANY_BAD, 1.0, True, "ppo"]:
        label = "removed" if value is _REMOVE else repr(value)
        cases.append((f"ppo={label}", json.dumps(_set(good, "ppo", value)).encode(), "ppo"))
    cases.append(("ppo.unknown_key", json.dumps(_set(good, "ppo.learning_rat", 1e-3)).encode(), "learning_rat"))
    cases.append(("unknown_key", json.dumps(_set(good, "n_env", 2)).encode(), "n_env"))
    # a valid config of the other robot: the model and statistics in the folder do not fit it
    arm = config_to_json(make_config("arm", safety="sampled", timesteps=FIXTURE_STEPS, n_envs=N_ENVS, seed=0))
    cases.append(("config of another env", json.dumps(arm).encode(), "model.zip"))
    full = json.dumps(good, indent=2).encode()
    for n in (0, 1, 2, 10, len(full) // 3, len(full) // 2, len(full) - 2, len(full) - 1):
        cases.append((f"truncated to {n} bytes", full[:n], "config.json"))
    rng = random.Random(12)
    for n in (1, 16, 512, 4096):
        cases.append((f"{n} random bytes", bytes(rng.randrange(256) for _ in range(n)), "config.json"))
    cases += [
        ("NUL bytes", b"\x00" * 64, "config.json"),
        ("invalid UTF-8", full.replace(b'"sampled"', b'"\xff\xfe"'), "config.json"),
        ("UTF-8 byte-order mark", b"\xef\xbb\xbf" + full, "config.json"),
        ("not JSON", b"env_id = pendulum\n", "config.json"),
        ("JSON null", b"null", "config.json"),
        ("JSON list", b"[1, 2, 3]", "config.json"),
        ("JSON string", b'"config"', "config.json"),
        ("JSON number", b"1", "config.json"),
        ("deeply nested", b"[" * 100_000 + b"]" * 100_000, "config.json"),
        ("empty object", b"{}", "config.json"),
    ]
    return cases


def test_damaged_config_variants_are_rejected_by_the_typed_config():
    """Unit level: each generated config is refused by TrainConfig.from_dict(complete=True) or load_config."""
    from safe_energy_gym.errors import SafeEnergyGymError

    accepted = []
    for name, data, _ in _damaged_config_cases():
        try:
            obj = json.loads(data.decode("utf-8"))
        except (UnicodeDecodeError, ValueError, RecursionError):
            continue  # not JSON: load_config's part, tested through the CLI below
        if name == "config of another env":
            continue  # a valid config; it only does not fit the folder's model
        if not isinstance(obj, dict) or obj.get("format") != 1 or isinstance(obj.get("format"), bool) \
                or not isinstance(obj.get("library_version"), str):
            continue  # the envelope is load_config's part
        try:
            TrainConfig.from_dict(obj, complete=True)
        except SafeEnergyGymError:
            continue
        accepted.append(name)
    assert not accepted, f"accepted: {accepted}"


def test_resume_with_damaged_config_changes_no_file_and_exits_2(copy_run):
    cases = [(name, (data, word)) for name, data, word in _damaged_config_cases()]
    assert len(cases) > 200

    def run_case(name, case):
        data, word = case
        run = copy_run(f"case{abs(hash(name))}")
        (run / "config.json").write_bytes(data)
        before = _snapshot(run)
        rc, _, err = _run("train", "--out", run, *RESUME)
        why = _problem(rc, err, (word if word in err else word.replace("_", "-"),
                                 "config.json" if word != "model.zip" else "model.zip"))
        if why is None and not any(fix in err for fix in ("restore", "another --out")):
            why = f"names no fix: {err!r}"
        if why is None and _snapshot(run) != before:
            why = "the folder changed"
        shutil.rmtree(run)
        return why

    _check_cases(cases, run_case)


def test_evaluate_with_damaged_config_is_one_line_exit_2_and_writes_nothing(copy_run):
    cases = [(name, (data, word)) for name, data, word in _damaged_config_cases()]
    run = copy_run()
    before_all = _snapshot(run)

    def run_case(name, case):
        data, word = case
        (run / "config.json").write_bytes(data)
        before = _snapshot(run)
        rc, _, err = _run("evaluate", run, "--masses", 1, "--episodes", 1, "--no-plots")
        why = _problem(rc, err, (word if word in err else word.replace("_", "-"),))
        if why is None and _snapshot(run) != before:
            why = "the folder changed"
        return why

    _check_cases(cases, run_case)
    assert set(_snapshot(run)) == set(before_all)


def _model_cases(model: bytes) -> list[tuple[str, bytes]]:
    n = len(model)
    cases = [(f"model.zip truncated to {k} bytes", model[:k])
             for k in sorted({0, 1, 4, 22, 100, 1000, n // 8, n // 4, n // 2, 3 * n // 4, n - 100, n - 22, n - 1})]
    rng = random.Random(7)
    cases.append(("random bytes", bytes(rng.randrange(256) for _ in range(n))))
    cases.append(("zip magic then garbage", b"PK\x03\x04" + bytes(rng.randrange(256) for _ in range(4096))))
    # one flipped byte in each member's stored data: a CRC error
    with zipfile.ZipFile(io.BytesIO(model)) as zf:
        infos = zf.infolist()
        members = {i.filename: zf.read(i.filename) for i in infos}
    for info in infos:
        if info.compress_size < 8:
            continue
        pos = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra) + info.compress_size // 2
        flipped = bytearray(model)
        flipped[pos] ^= 0xFF
        cases.append((f"a flipped byte in {info.filename}", bytes(flipped)))

    def rezip(drop=(), replace=None) -> bytes:
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zf:
            for name, data in members.items():
                if name not in drop:
                    zf.writestr(name, (replace or {}).get(name, data))
        return buf.getvalue()

    for name in ("data", "policy.pth", "policy.optimizer.pth"):
        cases.append((f"zip without {name}", rezip(drop=(name,))))
    cases.append(("an empty zip", rezip(drop=tuple(members))))
    cases.append(("data is not JSON", rezip(replace={"data": b"not json"})))
    cases.append(("data is a JSON list", rezip(replace={"data": b"[]"})))
    data = json.loads(members["data"])
    data["observation_space"][":serialized:"] = "Z2FyYmFnZQ=="  # base64 of garbage
    cases.append(("observation space does not unpickle", rezip(replace={"data": json.dumps(data).encode()})))
    cases.append(("policy.pth is garbage", rezip(replace={"policy.pth": b"\x00" * 256})))
    cases.append(("a text file", b"this is not a model\n" * 10))
    return cases


def _repickle(stats) -> bytes:
    """Pickle a VecNormalize loaded from a pickle (SB3's __getstate__ drops attributes the load did not restore)."""
    stats.class_attributes, stats.returns = {}, np.zeros(1)
    return pickle.dumps(stats)


def _pickle_cases(good: bytes) -> list[tuple[str, bytes]]:
    cases = [(f"vecnormalize.pkl truncated to {k} bytes", good[:k])
             for k in sorted({0, 1, 2, 10, len(good) // 4, len(good) // 2, len(good) - 2, len(good) - 1})]
    rng = random.Random(3)
    cases += [
        ("random bytes", bytes(rng.randrange(256) for _ in range(len(good)))),
        ("pickle protocol header then garbage", b"\x80\x04" + bytes(rng.randrange(256) for _ in range(64))),
        ("a pickled dict", pickle.dumps({"obs_rms": None})),
        ("a pickled list", pickle.dumps([1, 2, 3])),
        ("a pickled None", pickle.dumps(None)),
        ("a pickled int", pickle.dumps(5)),
        ("a class that is not installed", b"cno_such_module_for_this_test\nThing\n(tR."),
        ("a text file", b"mean: 0\nvar: 1\n"),
    ]
    wrong_shape = pickle.loads(good)  # (a VecNormalize without venv does not deepcopy)
    wrong_shape.obs_rms.mean = np.zeros(7)
    wrong_shape.obs_rms.var = np.ones(7)
    cases.append(("statistics of another observation shape", _repickle(wrong_shape)))
    nan_var = pickle.loads(good)  # (a VecNormalize without venv does not deepcopy)
    nan_var.obs_rms.var = np.full_like(nan_var.obs_rms.var, np.nan)
    cases.append(("NaN variance", _repickle(nan_var)))
    neg_var = pickle.loads(good)  # (a VecNormalize without venv does not deepcopy)
    neg_var.ret_rms.var = np.array(-1.0)
    cases.append(("negative return variance", _repickle(neg_var)))
    cases.append(("removed", None))
    return cases


def _damage_file_cases(run_case_for, copy_run, filename: str, cases):
    def run_case(name, data):
        run = copy_run(f"case{abs(hash(name))}")
        if data is None:
            (run / filename).unlink()
        else:
            (run / filename).write_bytes(data)
        why = run_case_for(run, name)
        shutil.rmtree(run)
        return why

    _check_cases(cases, run_case)


def _resume_case(filename):
    def case(run, name):
        before = _snapshot(run)
        rc, _, err = _run("train", "--out", run, *RESUME)
        why = _problem(rc, err, (filename,))
        if why is None and _snapshot(run) != before:
            why = "the folder changed"
        return why

    return case


def _evaluate_case(filename):
    def case(run, name):
        before = _snapshot(run)
        rc, _, err = _run("evaluate", run, "--masses", 1, "--episodes", 1, "--no-plots")
        why = _problem(rc, err, (filename,))
        if why is None and _snapshot(run) != before:
            why = "the folder changed (eval files written?)"
        return why

    return case


def test_resume_with_damaged_model_zip_changes_no_file_and_exits_2(trained, copy_run):
    cases = _model_cases((trained / "model.zip").read_bytes())
    assert len(cases) >= 25
    _damage_file_cases(_resume_case("model.zip"), copy_run, "model.zip", cases)


def test_evaluate_with_damaged_model_zip_is_one_line_exit_2_and_writes_nothing(trained, copy_run):
    cases = _model_cases((trained / "model.zip").read_bytes())
    _damage_file_cases(_evaluate_case("model.zip"), copy_run, "model.zip", cases)


def test_resume_with_damaged_vecnormalize_changes_no_file_and_exits_2(trained, copy_run):
    cases = _pickle_cases((trained / "vecnormalize.pkl").read_bytes())
    _damage_file_cases(_resume_case("vecnormalize.pkl"), copy_run, "vecnormalize.pkl", cases)


def test_evaluate_with_damaged_vecnormalize_is_one_line_exit_2_and_writes_nothing(trained, copy_run):
    cases = _pickle_cases((trained / "vecnormalize.pkl").read_bytes())
    _damage_file_cases(_evaluate_case("vecnormalize.pkl"), copy_run, "vecnormalize.pkl", cases)


def test_resume_with_damaged_summary_changes_no_file_and_exits_2(trained, copy_run):
    good = json.loads((trained / "train_summary.json").read_text())
    cases = [(f"truncated to {k} bytes", json.dumps(good).encode()[:k]) for k in (0, 1, 20, 200)]
    cases += [("binary", b"\xff\x00" * 20), ("a JSON list", b"[]"), ("runs=-1", json.dumps({**good, "runs": -1}).encode()),
              ("runs='2'", json.dumps({**good, "runs": "2"}).encode()),
              ("safety is a list", json.dumps({**good, "safety": [1]}).encode())]
    for key in ("violations", "steps", "episodes"):
        for bad in ("many", -3, 1.5, None):
            safety = {**good["safety"], key: bad}
            cases.append((f"safety.{key}={bad!r}", json.dumps({**good, "safety": safety}).encode()))
    _damage_file_cases(_resume_case("train_summary.json"), copy_run, "train_summary.json", cases)


def test_evaluate_help_and_readme_say_a_run_folder_is_trusted_code():
    rc, out, _ = _run("evaluate", "--help")
    assert rc == 0
    text = " ".join(out.split())
    assert "trusted code" in text and "vecnormalize.pkl is a Python pickle" in text, text
    readme = " ".join((REPO / "README.md").read_text().split())
    at = readme.index("safe-energy-gym evaluate runs/demo")
    assert "trusted code" in readme[at: at + 3000] and "pickle" in readme[at: at + 3000]


# --- unwritable --out ---------------------------------------------------------------------------------

@contextlib.contextmanager
def _read_only(folder: Path):
    """Make ``folder`` refuse new files: chmod 555, or as root (where chmod does not stop writes)
    ``chattr +i``; skip the case when neither works here."""
    if os.geteuid() != 0:
        folder.chmod(0o555)
        try:
            yield
        finally:
            folder.chmod(0o755)
        return
    chattr = shutil.which("chattr")
    ok = chattr is not None and subprocess.run([chattr, "+i", str(folder)], capture_output=True).returncode == 0
    try:
        if ok:
            probe = folder / ".probe"
            try:
                probe.write_bytes(b"")
                probe.unlink()
                ok = False
            except OSError:
                pass
        if not ok:
            pytest.skip("running as root, and `chattr +i` is unavailable here: cannot make a folder read-only "
                        "(the --out-under-a-file cases still run)")
        yield
    finally:
        if chattr is not None:
            subprocess.run([chattr, "-i", str(folder)], capture_output=True)


def test_out_under_a_regular_file_is_one_line_exit_2_for_train_and_evaluate(trained, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_bytes(b"precious")
    cases = [
        ("train, --out under a file", ("train", "--out", blocker / "run", "--timesteps", 64, "--no-progress")),
        ("train, --out two levels under a file",
         ("train", "--out", blocker / "x" / "run", "--timesteps", 64, "--no-progress")),
        ("evaluate, --out under a file",
         ("evaluate", trained, "--masses", 1, "--episodes", 1, "--out", blocker / "eval")),
    ]
    before = _snapshot(tmp_path)
    run_before = _snapshot(trained)

    def run_case(name, argv):
        rc, _, err = _run(*argv)
        why = _problem(rc, err, ("--out", "a_file"))
        if why is None and (_snapshot(tmp_path) != before or _snapshot(trained) != run_before):
            why = "something changed"
        return why

    _check_cases(cases, run_case)


def test_read_only_out_is_one_line_exit_2_and_changes_nothing(trained, copy_run, tmp_path):
    run = copy_run()
    empty = tmp_path / "empty"
    empty.mkdir()
    eval_out = tmp_path / "eval"
    eval_out.mkdir()
    cases = [
        ("train into a read-only empty folder", (empty, ("train", "--out", empty, "--timesteps", 64, "--no-progress"))),
        ("train --resume of a read-only run", (run, ("train", "--out", run, *RESUME))),
        ("evaluate into its read-only run folder", (run, ("evaluate", run, "--masses", 1, "--episodes", 1))),
        ("evaluate into a read-only --out",
         (eval_out, ("evaluate", trained, "--masses", 1, "--episodes", 1, "--out", eval_out))),
    ]

    def run_case(name, case):
        folder, argv = case
        before = _snapshot(folder)
        with _read_only(folder):
            rc, _, err = _run(*argv)
        why = _problem(rc, err, ("cannot write", str(folder)))
        if why is None and _snapshot(folder) != before:
            why = "the folder changed"
        return why

    _check_cases(cases, run_case)


# --- the folder lock ----------------------------------------------------------------------------------

_HOLDER = (
    "import sys\n"
    "from safe_energy_gym.agents.storage import lock_run_dir\n"
    "with lock_run_dir(sys.argv[1], exclusive=sys.argv[2] == 'exclusive'):\n"
    "    print('locked', flush=True)\n"
    "    sys.stdin.read()\n"
)


@contextlib.contextmanager
def _held_by_another_process(folder: Path, mode: str = "exclusive"):
    """A second Python process holding the lock of ``folder`` until the block ends."""
    proc = subprocess.Popen([sys.executable, "-c", _HOLDER, str(folder), mode], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.strip() == "locked", (line, proc.stderr.read() if proc.poll() is not None else "")
        yield proc
    finally:
        if proc.poll() is None:
            proc.stdin.close()
            proc.wait(timeout=30)


def test_commands_on_a_folder_another_process_holds_exit_2_and_change_nothing(trained, copy_run, tmp_path):
    run = copy_run()
    eval_out = tmp_path / "eval"
    eval_out.mkdir()
    (eval_out / "eval.json").write_text("{}")
    cases = [
        ("train --resume while another process trains it", ("exclusive", run, ("train", "--out", run, *RESUME))),
        ("train --resume while an evaluate reads it", ("shared", run, ("train", "--out", run, *RESUME))),
        ("evaluate while another process trains it",
         ("exclusive", run, ("evaluate", run, "--masses", 1, "--episodes", 1, "--out", tmp_path / "e2"))),
        ("evaluate into a run another evaluate reads", ("shared", run, ("evaluate", run, "--masses", 1,
                                                                       "--episodes", 1))),
        ("evaluate into an --out another evaluate writes",
         ("exclusive", eval_out, ("evaluate", trained, "--masses", 1, "--episodes", 1, "--out", eval_out))),
    ]

    def run_case(name, case):
        mode, folder, argv = case
        before, run_before = _snapshot(folder), _snapshot(run)
        with _held_by_another_process(folder, mode):
            rc, _, err = _run(*argv)
        why = _problem(rc, err, ("in use by another process", str(folder)))
        if why is None and (_snapshot(folder) != before or _snapshot(run) != run_before):
            why = "a folder changed"
        if why is None and (tmp_path / "e2").exists():
            why = "evaluate created its --out"
        return why

    _check_cases(cases, run_case)
    # the holders are gone: the same commands now work
    rc, _, err = _run("train", "--out", run, *RESUME)
    assert rc == 0, err


def _cli_process(*argv) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "safe_energy_gym.cli", *map(str, argv)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_two_trains_on_the_same_new_out_one_wins_the_other_exits_2(tmp_path):
    out = tmp_path / "run"
    argv = ("train", "--env", "pendulum", "--timesteps", 2048, "--n-envs", N_ENVS, "--out", out, "--no-progress")
    procs = {seed: _cli_process(*argv, "--seed", seed) for seed in (1, 2)}
    results = {}
    for seed, p in procs.items():
        so, se = p.communicate(timeout=300)
        results[seed] = (p.returncode, so, se)
    codes = sorted(rc for rc, _, _ in results.values())
    assert codes == [0, 2], {s: (rc, err[-500:]) for s, (rc, _, err) in results.items()}
    (winner,) = [s for s, (rc, _, _) in results.items() if rc == 0]
    (loser,) = [s for s, (rc, _, _) in results.items() if rc == 2]
    rc, so, se = results[loser]
    assert so == "" and _problem(rc, se) is None, se
    assert "in use by another process" in se or "already exists" in se, se
    # every file is the winner's: its config, and one run of its steps
    assert json.loads((out / "config.json").read_text())["seed"] == winner
    summary = json.loads((out / "train_summary.json").read_text())
    assert summary["runs"] == 1 and summary["timesteps_total"] == summary["safety"]["steps"]
    assert not list(out.glob(".*.tmp"))


def _lines(stream) -> queue.Queue:
    q: queue.Queue = queue.Queue()

    def pump():
        for line in stream:
            q.put(line)
        q.put(None)

    threading.Thread(target=pump, daemon=True).start()
    return q


def test_resume_while_another_train_runs_exits_2_and_a_sigkilled_trainer_leaves_no_lock(copy_run):
    run = copy_run()
    long = _cli_process("train", "--out", run, "--resume", "--timesteps", 10**7, "--checkpoint-every", 512,
                        "--no-progress")
    try:
        err = _lines(long.stderr)
        deadline = time.monotonic() + 120
        while True:  # wait until it trains (it logs "training ..." once the folder is locked and loaded)
            line = err.get(timeout=max(deadline - time.monotonic(), 0.1))
            assert line is not None, f"the first train ended early: rc {long.wait()}"
            if line.startswith("training "):
                break
        summary_before = json.loads((run / "train_summary.json").read_text())
        rc, out, se = _run("train", "--out", run, *RESUME)
        assert _problem(rc, se, ("in use by another process",)) is None, se
        assert out == ""
        assert long.poll() is None, "the first train stopped"
    finally:
        long.send_signal(signal.SIGKILL)
        long.wait(timeout=30)
    # the killed process left no lock (the kernel dropped it) and whole files: resuming works and continues
    after_kill = json.loads((run / "train_summary.json").read_text())
    assert after_kill["timesteps_total"] >= summary_before["timesteps_total"]
    rc, out, se = _run("train", "--out", run, *RESUME)
    assert rc == 0, se
    final = json.loads((run / "train_summary.json").read_text())
    assert final["timesteps_total"] >= after_kill["timesteps_total"] + 64
    assert final["runs"] >= after_kill["runs"] + 1
    assert not list(run.glob(".*.tmp")), "a stale temporary was left"
