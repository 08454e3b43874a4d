"""`hive.py train` through the real CLI: it learns something, saves, resumes, stops cleanly."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import torch

import hive
from ppo.checkpoint import load_checkpoint, load_policy

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY = ["--worlds", "8", "--no-compile", "--ppo.steps-per-env", "4", "--ppo.epochs", "2", "--ppo.minibatches", "2",
        "--ppo.save-interval", "1", "--width", "16", "--heads", "2", "--sim.num-cubes", "1"]


def train(tmp_path, *args):
    cmd = [sys.executable, os.path.join(ROOT, "hive.py"), "train", "--logdir", str(tmp_path), *TINY, *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300)


def metrics(run_dir):
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def test_train_saves_resumes_and_continues_the_optimizer(tmp_path):
    r = train(tmp_path, "--run", "t", "--iterations", "2", "--ants", "2-3", "--model", "hive-lstm")
    assert r.returncode == 0, r.stderr[-2000:]
    run = tmp_path / "t"
    first, second = load_checkpoint(run / "model_0.pt"), load_checkpoint(run / "model_1.pt")
    assert second["iter"] == 1 and load_checkpoint(run / "latest.pt")["iter"] == 1
    changed = [k for k in first["actor_state_dict"] if not torch.equal(first["actor_state_dict"][k],
                                                                       second["actor_state_dict"][k])]
    assert "pool.query" in changed and "lstm.weight_ih_l0" in changed
    info = second["infos"]["hive"]
    assert info["sim"]["num_ants"] == 3 and info["sim"]["min_active_ants"] == 2 and info["env_steps"] == 2 * 8 * 4
    actor, model, _ = load_policy(run / "latest.pt", num_ants=6)  # a 3-slot model acts with 6 ants
    assert model.model == "hive-lstm" and model.width == 16

    r = train(tmp_path, "--run", "t", "--iterations", "3", "--resume")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "resuming run 't' after iteration 1" in r.stdout
    config = json.loads((run / "config.json").read_text())  # the resumed checkpoint's progress is not config
    assert config["iterations"] == 3 and config["seed"] == 0 and not {"iteration", "wall_s", "env_steps"} & set(config)
    third = load_checkpoint(run / "latest.pt")
    assert third["iter"] == 2 and third["infos"]["hive"]["env_steps"] == 3 * 8 * 4
    steps = lambda c: max(int(s["step"]) for s in c["optimizer_state_dict"]["state"].values())
    assert steps(second) == 2 * 2 * 2 and steps(third) == 3 * 2 * 2  # Adam's counters went on from the checkpoint
    assert [m["iteration"] for m in metrics(run)] == [0, 1, 2]
    assert all(m["env_steps_per_s"] > 0 and m["reward_per_step"] is not None for m in metrics(run))


def test_ctrl_c_finishes_the_iteration_and_saves(tmp_path):
    cmd = [sys.executable, os.path.join(ROOT, "hive.py"), "train", "--logdir", str(tmp_path), *TINY,
           "--run", "c", "--iterations", "100000", "--ppo.save-interval", "1000"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    deadline = time.time() + 120
    while not (tmp_path / "c" / "metrics.jsonl").exists() and time.time() < deadline:
        time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err[-2000:]
    assert "stopped after iteration" in out
    saved = load_checkpoint(tmp_path / "c" / "latest.pt")
    assert saved["iter"] == metrics(tmp_path / "c")[-1]["iteration"]


@pytest.mark.parametrize("argv,message", [
    (["--ants", "0"], "--ants '0' is invalid"),
    (["--seed", "1000000"], "training seeds are 0 .. 999999"),
    (["--resume", "--run", "none"], "has no checkpoint"),
    (["--device", "cuda:0"], "no CUDA device"),
    (["--max-minutes", "0"], "--max-minutes 0.0 is invalid"),
    (["--ema", "1"], "--ema 1.0 is invalid: give a decay between 0 and 1"),
    (["--anneal-std", "0.1"], "--anneal-std 0.1 is invalid: it lowers the cap set by --max-std (here None)"),
    (["--anneal-std", "2", "--max-std", "1"], "--anneal-std 2.0 is invalid"),
    (["--anneal-std", "1e-4", "--max-std", "1"], "a value in [0.001, --max-std]"),
    (["--anneal-std", "0.1", "--max-std", "1", "--anneal-window", "0.8", "0.5"], "--anneal-window 0.8 0.5 is invalid"),
    (["--anneal-window", "0.2", "0.5"], "give --anneal-std with it"),
    (["--anneal-std", "0.1", "--max-std", "1", "--compile-networks"], "cannot run with --compile-networks"),
])
def test_bad_train_flags_are_one_sentence(tmp_path, capsys, argv, message):
    if "cuda" in argv[-1] and torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    assert hive.main(["train", "--logdir", str(tmp_path), "--no-compile", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.startswith("error: ") and err.count("\n") == 1


def test_bad_model_flags_are_refused_while_parsing(capsys):
    with pytest.raises(SystemExit) as e:  # tyro reports a dataclass's own check in its error box
        hive.main(["train", "--pooling", "none", "--model", "hive-lstm"])
    assert e.value.code == 2
    err = " ".join(capsys.readouterr().err.replace("│", " ").split())
    assert "ModelConfig.pooling = 'none' is invalid: the recurrent model needs a team command" in err


def test_an_existing_run_is_not_overwritten(tmp_path):
    run = tmp_path / "x"
    run.mkdir()
    (run / "latest.pt").write_bytes(b"precious")
    assert hive.main(["train", "--logdir", str(tmp_path), "--run", "x", "--no-compile"]) == 2
    assert (run / "latest.pt").read_bytes() == b"precious"


def test_a_time_budget_stops_and_saves_and_a_resume_past_it_does_nothing(tmp_path):
    r = train(tmp_path, "--run", "m", "--iterations", "100000", "--ppo.save-interval", "1000", "--max-minutes", "1e-9")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "time budget reached" in r.stdout and "Continue with a higher --max-minutes and --resume" in r.stdout
    saved = load_checkpoint(tmp_path / "m" / "latest.pt")
    assert saved["iter"] == 0 and [m["iteration"] for m in metrics(tmp_path / "m")] == [0]  # one iteration, then saved
    r = train(tmp_path, "--run", "m", "--iterations", "100000", "--max-minutes", "1e-9", "--resume")
    assert r.returncode == 0 and "Raise --max-minutes to train further" in r.stdout
    assert load_checkpoint(tmp_path / "m" / "latest.pt")["iter"] == 0  # nothing trained, nothing overwritten


def test_init_from_starts_a_new_run_from_a_checkpoints_weights_and_refuses_another_model(tmp_path, capsys):
    r = train(tmp_path, "--run", "base", "--iterations", "1")
    assert r.returncode == 0, r.stderr[-2000:]
    base = load_checkpoint(tmp_path / "base" / "latest.pt")
    # a step size of 1e-12 leaves the weights where they started: the base's, not a fresh draw
    still = ["--iterations", "1", "--ppo.schedule", "fixed", "--ppo.learning-rate", "1e-12", "--seed", "5"]
    for name, extra in (("ft", ["--init-from", str(tmp_path / "base" / "latest.pt")]), ("fresh", [])):
        r = train(tmp_path, "--run", name, *still, *extra)
        assert r.returncode == 0, r.stderr[-2000:]
    ft, fresh = (load_checkpoint(tmp_path / n / "latest.pt") for n in ("ft", "fresh"))
    for k, v in base["actor_state_dict"].items():
        torch.testing.assert_close(ft["actor_state_dict"][k], v, atol=1e-9, rtol=0)
    assert not torch.allclose(fresh["actor_state_dict"]["encoder.0.weight"], base["actor_state_dict"]["encoder.0.weight"])
    info = ft["infos"]["hive"]
    assert info["init_from"]["iteration"] == 0 and info["env_steps"] == 8 * 4 and ft["iter"] == 0  # counters from 0
    capsys.readouterr()
    assert hive.main(["train", "--logdir", str(tmp_path), "--run", "w", "--no-compile", "--width", "32",
                      "--init-from", str(tmp_path / "base" / "latest.pt")]) == 2
    err = capsys.readouterr().err
    assert "holds another model (width 16 there, 32 here; heads 2 there, 8 here)" in err and err.count("\n") == 1
    assert not (tmp_path / "w").exists()


def test_a_budget_reached_on_the_last_iteration_says_the_run_is_finished(tmp_path):
    r = train(tmp_path, "--run", "f", "--iterations", "1", "--max-minutes", "1e-9")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "finished after iteration 0, the last" in r.stdout and "higher --max-minutes" not in r.stdout
    assert load_checkpoint(tmp_path / "f" / "latest.pt")["iter"] == 0


def test_the_running_weight_average_follows_its_formula_across_a_resume_and_exports(tmp_path):
    """--ema 0.75: after iteration 0 the average is that iteration's weights; after each later
    one it is 0.75 x the previous average + 0.25 x the new weights (float64, checked against the
    periodic checkpoints), a resume continues it, and the export evaluates as a checkpoint."""
    r = train(tmp_path, "--run", "e", "--iterations", "2", "--ema", "0.75")
    assert r.returncode == 0, r.stderr[-2000:]
    r = train(tmp_path, "--run", "e", "--iterations", "3", "--resume")  # the decay comes from the checkpoint
    assert r.returncode == 0, r.stderr[-2000:]
    ck = [load_checkpoint(tmp_path / "e" / f"model_{i}.pt") for i in range(3)]
    assert [c["ema"]["updates"] for c in ck] == [1, 2, 3] and ck[2]["ema"]["decay"] == 0.75
    for part in ("actor_state_dict", "critic_state_dict"):
        for name, w in ck[0][part].items():
            if not w.is_floating_point():
                continue
            assert torch.equal(ck[0]["ema"][part][name], w.double())
            for i in (1, 2):
                want = 0.75 * ck[i - 1]["ema"][part][name] + 0.25 * ck[i][part][name].double()
                torch.testing.assert_close(ck[i]["ema"][part][name], want, rtol=1e-12, atol=1e-12)
    assert not torch.equal(ck[2]["ema"]["actor_state_dict"]["pool.query"], ck[2]["actor_state_dict"]["pool.query"])

    script = os.path.join(ROOT, "scripts", "average_checkpoints.py")
    run = lambda *a: subprocess.run([sys.executable, script, *a], capture_output=True, text=True, cwd=ROOT)  # noqa: E731
    r = run("--ema", str(tmp_path / "e" / "latest.pt"), "--out", str(tmp_path / "ema.pt"))
    assert r.returncode == 0 and "3 updates, decay 0.75" in r.stdout, r.stderr[-2000:]
    out = load_checkpoint(tmp_path / "ema.pt")
    assert "ema" not in out and out["infos"]["ema"]["updates"] == 3
    assert out["actor_state_dict"]["pool.query"].dtype == torch.float32
    torch.testing.assert_close(out["actor_state_dict"]["pool.query"],
                               ck[2]["ema"]["actor_state_dict"]["pool.query"].float())
    actor, _, _ = load_policy(tmp_path / "ema.pt")
    torch.testing.assert_close(actor.state_dict()["pool.query"], out["actor_state_dict"]["pool.query"])

    r = train(tmp_path, "--run", "e", "--iterations", "4", "--resume", "--ema", "0.5")  # another decay: a new average
    assert r.returncode == 0 and "the checkpoint's average (decay 0.75) is dropped" in r.stdout, r.stderr[-2000:]
    last = load_checkpoint(tmp_path / "e" / "latest.pt")
    assert (last["ema"]["decay"], last["ema"]["updates"]) == (0.5, 1)
    assert torch.equal(last["ema"]["actor_state_dict"]["pool.query"], last["actor_state_dict"]["pool.query"].double())

    r = train(tmp_path, "--run", "plain", "--iterations", "1")
    assert r.returncode == 0, r.stderr[-2000:]
    r = run("--ema", str(tmp_path / "plain" / "latest.pt"), "--out", str(tmp_path / "none.pt"))
    assert r.returncode == 1 and "holds no running weight average; train with --ema DECAY" in r.stderr
    assert not (tmp_path / "none.pt").exists()


def test_metrics_pruning_drops_later_and_half_written_rows(tmp_path):
    from ppo.train import _prune_metrics

    path = tmp_path / "metrics.jsonl"
    path.write_text('{"iteration": 0}\n{"iteration": 1}\n{"iteration": 2}\n{"iterat')  # killed mid-append
    _prune_metrics(path, 1)
    assert path.read_text() == '{"iteration": 0}\n{"iteration": 1}\n'
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.jsonl"]  # no temporary file left


def test_a_fresh_run_drops_what_a_killed_attempt_wrote_before_its_first_checkpoint(tmp_path):
    from ppo.train import TrainArgs
    from ppo.train import train as train_in_process
    from nets.config import ModelConfig
    from ppo.config import PPOConfig
    from sim.config import SimConfig

    run = tmp_path / "k"
    run.mkdir()
    (run / "metrics.jsonl").write_text('{"iteration": 0, "env_steps": 999}\n{"iteration": 1, "env_steps": 1998}\n')
    (run / "command.txt").write_text("python hive.py train --run k --old-flags\n")
    train_in_process(TrainArgs(net=ModelConfig(width=16, heads=2), ants="3", worlds=4, iterations=1, run="k",
                               logdir=str(tmp_path), compile=False,
                               ppo=PPOConfig(steps_per_env=2, epochs=1, minibatches=1),
                               sim=SimConfig(num_cubes=1, max_barriers=1, max_steps=40)))
    rows = metrics(run)
    assert [m["iteration"] for m in rows] == [0] and rows[0]["env_steps"] == 4 * 2  # this run's row only
    assert "--old-flags" not in (run / "command.txt").read_text()


def test_std_cap_is_log_linear_inside_its_window():
    from ppo.train import std_cap
    w = (0.5, 0.75)
    assert std_cap(0.0, 1.0, 0.01, w) == 1.0 and std_cap(0.5, 1.0, 0.01, w) == 1.0
    assert std_cap(0.625, 1.0, 0.01, w) == pytest.approx(0.1)  # half way in log: sqrt(1 * 0.01)
    assert std_cap(0.75, 1.0, 0.01, w) == pytest.approx(0.01) and std_cap(1.5, 1.0, 0.01, w) == pytest.approx(0.01)


def test_annealing_lowers_the_std_the_checkpoints_hold_and_never_raises_it_on_a_resume(tmp_path):
    """--max-std 1 --anneal-std 0.25 over the whole run of 2 iterations: the cap after
    iteration 0 (progress 1/2) is sqrt(0.25) = 0.5, then 0.25. Resumed to 3 iterations, the
    schedule alone would give 0.25 ** (2/3) = 0.40 after iteration 1; the cap stays at 0.25."""
    r = train(tmp_path, "--run", "a", "--max-std", "1", "--anneal-std", "0.25", "--anneal-window", "0", "1",
              "--iterations", "2")
    assert r.returncode == 0, r.stderr[-2000:]
    r = train(tmp_path, "--run", "a", "--iterations", "3", "--resume")  # the schedule comes from the checkpoint
    assert r.returncode == 0, r.stderr[-2000:]
    m = metrics(tmp_path / "a")
    caps = [0.5, 0.25, 0.25]  # set after each iteration, for the next rollout
    assert [row["std_cap"] for row in m] == pytest.approx(caps)
    for i, cap in enumerate(caps):
        ck = load_checkpoint(tmp_path / "a" / f"model_{i}.pt")
        std = ck["actor_state_dict"]["distribution.log_std"].exp()
        assert (std <= cap * (1 + 1e-6)).all() and (std > 0.5 * cap).all()
        assert ck["infos"]["hive"]["anneal_std"] == 0.25 and ck["infos"]["hive"]["std_cap"] == pytest.approx(cap)
    # each update ran under the cap set before its rollout (its reported std is at most that)
    assert m[0]["policy_std"] <= 1 + 1e-6 and all(m[i]["policy_std"] <= caps[i - 1] * (1 + 1e-6) for i in (1, 2))
