"""Granular evaluation: each trial runs on its own bank bed. A granular episode's start is a function of
its bed alone (the bed holds the object and the inserted gripper), so trials that shared a bed would
repeat one trial rather than sample the scene."""

import json

import numpy as np
import pytest
import torch

from geodem.errors import ConfigError
from geodem_rl.config import TaskConfig, default_scene
from geodem_rl.env import RetrievalEnv
from geodem_rl.evaluate import bed_plan, evaluate, run_trials
from geodem_rl.provenance import provenance

NOOP = [1.0, 1.0, 1.0, 0.0]


def test_the_plan_gives_trial_i_bed_i_in_the_env_major_order_of_run_trials():
    assert bed_plan(3, 2) == [[0, 1], [2]]  # env 0 runs trials 0 and 1, env 1 trial 2
    assert bed_plan(5, 2) == [[0, 1, 2], [3, 4]]
    assert bed_plan(4, 4) == [[0], [1], [2], [3]]
    assert sorted(b for p in bed_plan(50, 10) for b in p) == list(range(50))


def test_a_granular_partial_drawn_from_the_old_shared_bank_is_not_resumed():
    # results written before one bed per trial drew every trial from a bank of 8 beds per object
    scene = default_scene("granular")
    origin = {k: v for k, v in provenance("granular", "fast").items() if k != "commit"}
    partial = {"method": "a2g", "mode": "granular", "physics": "fast", "trials_per_object": 50, "seed": 0,
               "force_noise_n": 0.2, "per_object": {"cube": 0.5}, "average": 0.5, "complete": False,
               "beads": 4000, **scene, **origin}
    with pytest.raises(ValueError, match="beds_per_object = None in the partial result, but this run has 50"):
        evaluate("a2g", "granular", ["cube", "ball"], 50, resume=partial, progress=False)


@pytest.fixture(scope="module")
def shallow():
    # a shallow bed (1000 beads) keeps the bank cheap, with a threshold its approach reaches; episodes
    # end by their 1-step time limit
    cfg = TaskConfig(mode="granular", objects=("cube",), num_envs=2, seed=7, beads=1000, beds_per_object=3,
                     max_episode_steps=1, force_threshold_n=1.0)
    return RetrievalEnv(cfg, progress=False)


def test_each_trial_of_a_planned_evaluation_starts_on_its_own_bed(shallow):
    env = shallow
    env.seed(7)
    env.plan_beds(bed_plan(3, env.num_envs))
    env.reset()  # as evaluate does: the plan starts with the next episode
    starts = []

    def noop(obs):
        starts.append(env.scene.object_state()["x"].copy())
        return torch.tensor([NOOP] * env.num_envs)

    beds = []
    won = run_trials(env, noop, 3, beds=beds)
    assert beds == [0, 1, 2] and won.shape == (3,)
    # the three trials began from three different beds: env 0's two episodes and env 1's differ
    first, second = starts[0], starts[1]
    assert not np.array_equal(first[0], first[1]) and not np.array_equal(first[0], second[0])
    # unplanned (training): beds are drawn at random from the bank, as before
    env.seed(7)
    env.reset()
    assert set(env.scene.bed_index.tolist()) <= {0, 1, 2}


def test_a_bed_plan_is_checked(shallow):
    with pytest.raises(ConfigError, match=r"plan: bed 3 is out of range: allowed an integer in \[0, 3\)"):
        shallow.plan_beds([[0], [3]])
    with pytest.raises(ConfigError, match="plan = 1 sequences is out of range: allowed one per env"):
        shallow.plan_beds([[0]])
    table = RetrievalEnv(TaskConfig(mode="tabletop", objects=("cube",), num_envs=1, seed=0), progress=False)
    with pytest.raises(ConfigError, match="granular mode only"):
        table.plan_beds([[0]])



def test_the_paired_difference_of_two_results_is_taken_trial_by_trial(tmp_path, capsys):
    from geodem_rl.evaluate import main, paired_difference

    common = {"mode": "granular", "physics": "fast", "trials_per_object": 4, "seed": 0, "beds_per_object": 4}
    a = dict(common, method="checkpoint", policy="geotact", per_object={"cube": 0.75, "ball": 0.5},
             outcomes={"cube": "1101", "ball": "0011"})
    b = dict(common, method="a2g", per_object={"cube": 0.5, "ball": 0.25}, outcomes={"cube": "1001", "ball": "0010"})
    d = paired_difference(a, b)
    diffs = np.array([0, 1, 0, 0, 0, 0, 0, 1], dtype=float)  # trial by trial, cube then ball
    assert d["difference"] == pytest.approx(0.25) == pytest.approx(np.mean([0.75, 0.5]) - np.mean([0.5, 0.25]))
    assert d["se"] == pytest.approx(diffs.std(ddof=1) / np.sqrt(8)) and d["trials"] == 8
    assert d["per_object"] == {"cube": 0.25, "ball": 0.25}
    # the same rates on other trials are not paired: another seed, or results without outcomes
    with pytest.raises(ValueError, match="paired: seed = 0 in the first result, 1 in the second"):
        paired_difference(a, dict(b, seed=1))
    with pytest.raises(ValueError, match="outcomes missing"):
        paired_difference(a, {k: v for k, v in b.items() if k != "outcomes"})
    pa, pb = tmp_path / "a.json", tmp_path / "b.json"
    pa.write_text(json.dumps(a))
    pb.write_text(json.dumps(b))
    assert main(["--paired", str(pa), str(pb)]) == 0
    assert f"geotact - a2g: +0.250 ± {d['se']:.3f} (standard error, 8 paired trials)" in capsys.readouterr().out
    pb.write_text(json.dumps(dict(b, beds_per_object=8)))
    assert main(["--paired", str(pa), str(pb)]) == 2 and "beds_per_object" in capsys.readouterr().err
    # a missed approach on the ball's bed 2: both re-drew, env-last, but not the same bed; that trial is
    # left out of the pairs, and the rest still pair on their beds
    a_off = dict(a, trial_beds={"ball": [0, 1, 3, 1]})
    d_off = paired_difference(a_off, dict(b, trial_beds={"ball": [0, 1, 3, 2]}))
    assert d_off["unpaired"] == 1 and d_off["trials"] == 7 and d["unpaired"] == 0
    assert d_off["per_object"] == {"cube": 0.25, "ball": 0.0}
    assert d_off["difference"] == pytest.approx(1 / 7)
    pa.write_text(json.dumps(a_off))
    pb.write_text(json.dumps(dict(b, trial_beds={"ball": [0, 1, 3, 2]})))
    assert main(["--paired", str(pa), str(pb)]) == 0
    assert "(standard error, 7 paired trials, 1 on different beds left out)" in capsys.readouterr().out
    # a partial result pairs on the objects it has so far; none in common is an error
    assert paired_difference(a, dict(b, per_object={"ball": 0.25}, outcomes={"ball": "0010"}))["per_object"] == \
        {"ball": 0.25}
    pb.write_text(json.dumps(dict(b, per_object={"ball": 0.25}, outcomes={"ball": "0010"}, complete=False)))
    assert main(["--paired", str(pa), str(pb)]) == 0
    # (the ball's trials 2 and 3 ran on beds 3 and 1 in the first result, on its planned 2 and 3 in this one)
    assert "(standard error, 2 paired trials, 2 on different beds left out, on the 1 of 2 objects both have)" in \
        capsys.readouterr().out
    with pytest.raises(ValueError, match="paired: no object in common"):
        paired_difference(a, dict(b, per_object={"clamp": 0.5}, outcomes={"clamp": "0011"}))
    # one bed per trial: a shorter result pairs with the first trials of a longer one (bank bed i does not
    # depend on the bank's size, tests/geodem/test_bed.py); shared banks and the table do not
    short = dict(a, trials_per_object=2, beds_per_object=2, per_object={"cube": 1.0, "ball": 0.0},
                 outcomes={"cube": "11", "ball": "00"})
    d_short = paired_difference(short, b)  # b: cube 1001, ball 0010
    assert d_short["trials"] == 4 and d_short["unpaired"] == 0
    assert d_short["per_object"] == {"cube": 0.5, "ball": 0.0} and d_short["difference"] == pytest.approx(0.25)
    assert paired_difference(b, short)["difference"] == pytest.approx(-0.25)
    with pytest.raises(ValueError, match="paired: trials_per_object = 2 in the first result, 4 in the second"):
        paired_difference(dict(short, beds_per_object=8), b)
    with pytest.raises(ValueError, match="paired: mode = 'tabletop'"):
        paired_difference(dict(short, mode="tabletop"), b)


def test_a_sweeps_off_plan_beds_are_kept_per_level_and_resumed():
    from geodem_rl.evaluate import _level_record, _result, _resumable

    levels = [0.0, 3.0]
    recs = [_level_record() for _ in levels]
    for rec, beds in zip(recs, ([0, 2, 2], None)):
        rec["per_object"]["cube"] = 2 / 3
        rec["sim_errors"]["cube"] = 0
        rec["outcomes"]["cube"] = "110"
        if beds:
            rec["trial_beds"]["cube"] = beds
    out = _result("a2g", "granular", "fast", 3, 0, levels, recs, True, 0.0, complete=False)
    assert out["trial_beds"] == {"cube": [0, 2, 2]}  # the table is the first level
    assert out["noise_sweep"][0]["trial_beds"] == {"cube": [0, 2, 2]} and "trial_beds" not in out["noise_sweep"][1]
    kept = _resumable(out, "a2g", "granular", "fast", 3, 0, levels, True, {})
    assert kept == recs


class _Built(Exception):
    pass


def test_a_new_training_run_banks_beds_no_evaluation_uses_and_an_old_run_keeps_its_own(tmp_path, monkeypatch):
    # a bank bed is a function of (scene seed, bed index, object, side); evaluate banks object k on
    # seed + 1000 k, so a training bank on the phase seed itself ("legacy") trains, for seed 0, on cube
    # beds 0, 7, 14, ... of the seed-0 evaluation
    from geodem.beds import bed_seed
    from geodem_rl import train

    ev = {s + 1000 * k for s in range(100) for k in range(30)}
    for phase_seed in [s + 1000 * k for s in range(20) for k in range(2)]:  # a curriculum's phases
        held = train.bank_seed(phase_seed, "granular", train.HELD_OUT)
        assert held >= 2**31 and held not in ev
        assert train.bank_seed(phase_seed, "granular", "legacy") == phase_seed
        assert train.bank_seed(phase_seed, "tabletop", train.HELD_OUT) == phase_seed  # no bank
    assert np.array_equal(bed_seed(0, 7).random(4), bed_seed(train.bank_seed(0, "granular", "legacy"), 7).random(4))
    assert not np.array_equal(bed_seed(0, 7).random(4),
                              bed_seed(train.bank_seed(0, "granular", train.HELD_OUT), 7).random(4))
    with pytest.raises(ValueError, match="bank_streams = 'new' is out of range"):
        train.bank_seed(0, "granular", "new")

    built = []

    def make_env(phase, args, seed, privileged_critic=False, draw_seed=None):
        built.append((phase.name, seed, draw_seed))
        raise _Built

    monkeypatch.setattr(train, "_make_env", make_env)
    run = tmp_path / "run"
    argv = ["--preset", "geotact-granular", "--objects", "cube", "--num-envs", "2", "--iterations", "1",
            "--run-dir", str(run)]
    with pytest.raises(_Built):
        train.main(argv)
    saved = json.loads((run / "run.json").read_text())
    assert saved["bank_streams"] == train.HELD_OUT
    assert built[-1] == ("granular", train.bank_seed(0, "granular", train.HELD_OUT), 0)  # the draws: seed 0

    del saved["bank_streams"]  # a run started before held-out bank seeds resumes on its own bank
    (run / "run.json").write_text(json.dumps(saved))
    with pytest.raises(_Built):
        train.main(["--run-dir", str(run), "--resume"])
    assert built[-1] == ("granular", 0, 0)
    assert json.loads((run / "run.json").read_text())["bank_streams"] == "legacy"
