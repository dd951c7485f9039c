"""Runs that live in the repository (geodem_rl.campaign): a packed run resumes where it stopped, the
packed runs committed under campaign/ restore into loadable checkpoints, and the stopping rule."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from geodem_rl.campaign import FILES, PACKED_WEIGHT_DTYPE, SCALES, SESSIONS, plateau, restore, save, status

REPO = Path(__file__).resolve().parents[2]
COMMITTED = sorted(p for p in (REPO / "campaign").glob("*") if (p / "state.json").is_file())
TINY = ["--preset", "geotact-tabletop", "--objects", "cube", "--num-envs", "2", "--seed", "0"]


def test_a_packed_run_resumes_from_its_packed_files(tmp_path):
    from geodem_rl.train import main

    run = tmp_path / "run"
    assert main([*TINY, "--iterations", "2", "--run-dir", str(run), "--ppo", "num_steps_per_env=6",
                 "save_interval=1"]) == 0
    full = torch.load(run / "tabletop" / "model_1.pt", weights_only=False)
    pack = tmp_path / "campaign" / "tiny"
    state = save(run, pack)
    assert sorted(p.name for p in pack.iterdir()) == sorted((*FILES, SESSIONS))
    first = json.loads((run / SESSIONS).read_text())
    assert len(first) == 1 and first[0]["first_iteration"] == 0
    assert state["trained_at"] == [first[0]["commit"]] and state["commit"] == first[0]["commit"]
    assert (state["iteration"], state["phase"], state["env_steps"]) == (1, "tabletop", full["infos"]["env_steps"])
    assert state["physics_version"] >= 1 and state["threshold_n"] > 0
    assert (pack / "checkpoint.pt").stat().st_size < 0.25 * (run / "tabletop" / "model_1.pt").stat().st_size
    packed = torch.load(pack / "checkpoint.pt", weights_only=False)
    assert not packed["optimizer_state_dict"]["state"]  # Adam's moments are left out,
    assert packed["optimizer_state_dict"]["param_groups"] == full["optimizer_state_dict"]["param_groups"]  # not its lr
    half = getattr(torch, PACKED_WEIGHT_DTYPE)
    # the actor's layer weights in float16, the critic's in int8 with a scale per row, all else exact
    for k, dtype in (("actor_state_dict", half), ("critic_state_dict", torch.int8)):
        weights = [n for n in full[k] if n.endswith("weight") and full[k][n].dim() == 2]
        assert len(weights) >= 3 and all(packed[k][n].dtype == dtype for n in weights)
        assert all(torch.equal(packed[k][n], full[k][n]) for n in full[k] if n not in weights)
    assert sorted(packed[SCALES]) == sorted(weights)  # (weights: the critic's, the loop's last)

    # a fresh machine: the run directory comes back from the packed files alone
    run2 = tmp_path / "elsewhere" / "run"
    ckpt = restore(pack, run2)
    assert ckpt == run2 / "tabletop" / "model_1.pt"
    back = torch.load(ckpt, weights_only=False)
    assert SCALES not in back
    for k in ("actor_state_dict", "critic_state_dict"):  # float32 again, within float16's rounding
        for n, w in full[k].items():
            assert back[k][n].dtype == w.dtype
            if w.is_floating_point() and not (k == "critic_state_dict" and n in weights):
                assert torch.allclose(back[k][n], w, rtol=2.0 ** -11, atol=1e-7), n
    for n in weights:  # the critic's: within half a step of int8, 1/254 of the row's largest magnitude
        w, row_max = full["critic_state_dict"][n], full["critic_state_dict"][n].abs().amax(dim=1, keepdim=True)
        err = (back["critic_state_dict"][n] - w).abs()
        assert bool((err <= row_max / 254 * (1 + 1e-5) + 1e-12).all()) and float(err.max()) > 0, n
    assert not back["optimizer_state_dict"]["state"]  # Adam starts afresh on resume
    assert json.loads((run2 / "run.json").read_text())["run_dir"] == str(run2)
    assert json.loads((run2 / SESSIONS).read_text()) == first
    with pytest.raises(ValueError, match="already holds"):  # never over a run as new as the pack
        restore(pack, run2)

    # and train --resume continues it: iteration 2, env steps going on, Adam from its first update
    assert main(["--run-dir", str(run2), "--resume", "--iterations", "3"]) == 0
    nxt = torch.load(run2 / "tabletop" / "model_2.pt", weights_only=False)
    assert nxt["iter"] == 2 and nxt["infos"]["env_steps"] == full["infos"]["env_steps"] + 6 * 2
    sessions = json.loads((run2 / SESSIONS).read_text())  # the resume is recorded after the first start
    assert sessions[:1] == first and len(sessions) == 2 and sessions[1]["first_iteration"] == 2
    step1 = max(float(s["step"]) for s in full["optimizer_state_dict"]["state"].values())
    step2 = max(float(s["step"]) for s in nxt["optimizer_state_dict"]["state"].values())
    assert step2 == pytest.approx(0.5 * step1)  # a fresh Adam: one iteration's updates (the first run had two)
    assert nxt["optimizer_state_dict"]["param_groups"][0]["lr"] > 0
    with (run2 / "episodes.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert rows and all(int(r["env_steps"]) <= nxt["infos"]["env_steps"] for r in rows)


def test_a_run_without_a_checkpoint_or_a_pack_without_its_files_is_refused(tmp_path):
    with pytest.raises(ValueError, match="holds no checkpoint"):
        save(tmp_path, tmp_path / "pack")
    (tmp_path / "pack").mkdir()
    with pytest.raises(ValueError, match="lacks run.json"):
        restore(tmp_path / "pack", tmp_path / "run")


@pytest.mark.parametrize("pack", COMMITTED, ids=[p.name for p in COMMITTED])
def test_the_committed_runs_restore_into_loadable_checkpoints(pack, tmp_path):
    from geodem_rl.policy import load_policy

    st = status(pack)
    ckpt = restore(pack, tmp_path / pack.name)
    saved = torch.load(ckpt, weights_only=False)
    assert saved["iter"] == st["iteration"] and saved["infos"]["env_steps"] == st["env_steps"]
    assert saved["infos"]["phase"] == st["phase"] and st["episodes"] > 0
    policy = load_policy(str(ckpt))
    obs = torch.zeros(3, int(saved["infos"]["obs_dim"]))
    assert policy(obs).shape == (3, 4)


def test_the_stopping_rule_reads_the_rise_of_the_running_success():
    steps = np.arange(1, 3001) * 10  # 3000 episodes over 30 000 env steps
    rising = (np.random.default_rng(0).random(3000) < np.linspace(0.2, 0.6, 3000)).astype(float)
    flat = np.tile([0.0, 1.0], 1500)  # exactly 0.5 over any even window
    r = plateau(rising, steps)
    assert not r["plateaued"] and r["rise"] > 0.1
    f = plateau(flat, steps)
    assert f["plateaued"] and abs(f["rise"]) < 1e-3
    # the running success 20 000 env steps ago is that of the episode then: a window of 1000 ending there
    assert f["running_span_ago"] == pytest.approx(flat[:1000].mean())
    short = plateau(flat[:1500], steps[:1500])  # 15 000 env steps: too short to judge
    assert not short["plateaued"] and short["rise"] is None
