"""The PPO policy: the multi-categorical distribution against brute force, the arctan MLP, and
training runs (resume, checkpoint evaluation, the gym view with a trained policy)."""

import csv
import itertools
import json

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from geodem_rl.policy import HIDDEN_DIMS, NVEC, Arctan, ArctanMLPModel, MultiCategorical, actor_cfg, load_policy


def _joint(logits: torch.Tensor, nvec) -> dict[tuple, torch.Tensor]:
    """Brute force: the probability of every joint action (product of per-head softmaxes), (B,)."""
    heads = torch.split(logits, list(nvec), dim=-1)
    probs = [torch.softmax(h.double(), -1) for h in heads]
    out = {}
    for combo in itertools.product(*[range(n) for n in nvec]):
        p = torch.ones(logits.shape[0], dtype=torch.float64)
        for k, c in enumerate(combo):
            p = p * probs[k][:, c]
        out[combo] = p
    return out


@pytest.mark.parametrize("nvec", [NVEC, (2, 3)])
def test_log_prob_entropy_kl_match_brute_force(nvec):
    g = torch.Generator().manual_seed(0)
    d = MultiCategorical(len(nvec), nvec=nvec)
    old_logits = 2.0 * torch.randn(5, sum(nvec), generator=g)
    new_logits = old_logits + torch.randn(5, sum(nvec), generator=g)
    joint_old, joint_new = _joint(old_logits, nvec), _joint(new_logits, nvec)
    assert sum(joint_old.values()) == pytest.approx(torch.ones(5, dtype=torch.float64))
    d.update(old_logits)
    for combo, p in joint_old.items():
        a = torch.tensor(combo, dtype=torch.float32).expand(5, len(nvec))
        assert torch.allclose(d.log_prob(a).double(), p.log(), atol=1e-5)
    entropy = -sum(p * p.log() for p in joint_old.values())
    assert torch.allclose(d.entropy.double(), entropy, atol=1e-5)
    kl = sum(joint_old[c] * (joint_old[c].log() - joint_new[c].log()) for c in joint_old)
    assert torch.allclose(d.kl_divergence((old_logits,), (new_logits,)).double(), kl, atol=1e-5)
    assert torch.all(d.kl_divergence((old_logits,), (old_logits,)).abs() < 1e-6)


def test_samples_follow_the_probabilities_and_argmax_is_deterministic():
    torch.manual_seed(1)
    d = MultiCategorical(4)
    logits = torch.tensor([[2.0, 0.0, -1.0, 0.0, 0.0, 0.0, -3.0, 3.0, 0.0, 1.0, -1.0]]).expand(20000, 11)
    d.update(logits)
    a = d.sample()
    assert a.dtype == torch.float32 and a.shape == (20000, 4)
    p0 = torch.softmax(logits[0, :3], -1)
    freq = torch.stack([(a[:, 0] == k).float().mean() for k in range(3)])
    assert torch.allclose(freq, p0, atol=0.015)
    assert d.deterministic_output(logits[:1]).tolist() == [[0.0, 0.0, 1.0, 0.0]]
    assert d.std.shape == (20000, 4) and torch.all(d.std >= 0)
    assert d.mean[0, 2].item() == pytest.approx((torch.softmax(logits[0, 6:9], -1) * torch.arange(3.0)).sum().item(),
                                                abs=1e-5)


def test_initial_grasp_probability():
    obs = TensorDict({"policy": torch.randn(7, 160)}, batch_size=[7])
    cfg = dict(actor_cfg())
    cfg.pop("class_name")
    actor = ArctanMLPModel(obs, {"actor": ["policy"]}, "actor", 4, **cfg)
    actor(obs, stochastic_output=True)
    p_grasp = torch.softmax(actor.mlp(obs["policy"])[:, -2:], -1)[:, 1]
    assert torch.allclose(p_grasp, torch.full((7,), 0.1), atol=0.02)


def test_arctan_mlp_has_five_linear_layers_and_rsl_rl_keys():
    from rsl_rl.models import MLPModel

    obs = TensorDict({"policy": torch.zeros(2, 160)}, batch_size=[2])
    ours = ArctanMLPModel(obs, {"actor": ["policy"]}, "actor", 1, hidden_dims=list(HIDDEN_DIMS))
    theirs = MLPModel(obs, {"actor": ["policy"]}, "actor", 1, hidden_dims=list(HIDDEN_DIMS), activation="elu")
    linear = [m for m in ours.mlp if isinstance(m, torch.nn.Linear)]
    assert len(linear) == 5 and all(m.out_features == 256 for m in linear[:-1])
    assert sum(isinstance(m, Arctan) for m in ours.mlp) == 4
    assert set(ours.state_dict()) == set(theirs.state_dict())
    x = torch.randn(3, 160)
    h = x
    for m in ours.mlp:
        h = m(h)
    manual = x
    for k, lin in enumerate(linear):
        manual = lin(manual)
        if k < 4:
            manual = torch.atan(manual)
    assert torch.allclose(h, manual)


def _train(tmp_path, *extra, iterations=2, steps=3):
    from geodem_rl.train import main

    argv = ["--preset", "geotact-tabletop", "--objects", "cube", "--num-envs", "2", "--iterations", str(iterations),
            "--run-dir", str(tmp_path / "run"), "--seed", "0", "--ppo", f"num_steps_per_env={steps}",
            "save_interval=1", *extra]
    assert main(argv) == 0
    return tmp_path / "run"


def test_resume_continues_iterations_optimizer_and_episode_log(tmp_path):
    run = _train(tmp_path, iterations=2, steps=6)  # 24 env steps: episodes end in them (this seed)
    ck = sorted((run / "tabletop").glob("model_*.pt"))
    assert [p.name for p in ck] == ["model_0.pt", "model_1.pt"]
    saved1 = torch.load(run / "tabletop" / "model_1.pt", weights_only=False)
    steps_at_1 = saved1["infos"]["env_steps"]
    with (run / "episodes.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert rows and all(int(r["env_steps"]) <= steps_at_1 for r in rows)
    # a killed run leaves episodes after its last checkpoint behind: resume drops them
    with (run / "episodes.csv").open("a") as f:
        f.write(f"tabletop,{steps_at_1 + 999},1,3\n")
    from geodem_rl.train import main

    assert main(["--preset", "geotact-tabletop", "--objects", "cube", "--num-envs", "2", "--iterations", "3",
                 "--run-dir", str(run), "--resume", "--ppo", "num_steps_per_env=6", "save_interval=1"]) == 0
    saved2 = torch.load(run / "tabletop" / "model_2.pt", weights_only=False)
    assert saved2["iter"] == 2
    assert saved2["infos"]["env_steps"] == steps_at_1 + 6 * 2
    # the optimiser state was loaded: Adam's step count went on from the checkpoint's
    step1 = max(s["step"] for s in saved1["optimizer_state_dict"]["state"].values())
    step2 = max(s["step"] for s in saved2["optimizer_state_dict"]["state"].values())
    updates = step1 / 2  # per iteration
    assert float(step2) == pytest.approx(float(step1 + updates))
    with (run / "episodes.csv").open() as f:
        assert all(int(r["env_steps"]) <= saved2["infos"]["env_steps"] for r in csv.DictReader(f))
    # a second run into the same folder without --resume is refused
    assert main(["--preset", "geotact-tabletop", "--objects", "cube", "--num-envs", "2", "--iterations", "1",
                 "--run-dir", str(run)]) == 2


def test_resume_keeps_the_killed_runs_seed_and_physics(tmp_path, monkeypatch):
    """Options not given again on --resume are the run's own (run.json), not the CLI's defaults;
    the resumed run draws fresh episode layouts instead of replaying the ones the run began with."""
    from geodem_rl.env import RetrievalEnv
    from geodem_rl.train import main, parse_args

    drawn, draw = [], RetrievalEnv._draw

    def spy(self, e):  # every episode layout the task draws: the object's (x, y)
        draw(self, e)
        drawn.append(tuple(np.round(self.scene.object_state()["x"][e, :2], 6)))

    monkeypatch.setattr(RetrievalEnv, "_draw", spy)
    run = tmp_path / "run"
    common = ["--run-dir", str(run), "--ppo", "num_steps_per_env=2", "save_interval=1"]
    assert main(["--preset", "geotact-tabletop", "--objects", "cube", "--num-envs", "2", "--iterations", "1",
                 "--seed", "3", *common]) == 0
    fresh, drawn[:] = drawn[:], []
    assert main(["--iterations", "2", "--resume", *common]) == 0
    # the resumed env keeps the run's scene and draws its first layouts from iteration 1's stream
    assert len(drawn) >= 2 and set(drawn).isdisjoint(fresh)
    saved = json.loads((run / "run.json").read_text())
    assert (saved["seed"], saved["physics"], saved["resume"], saved["iterations"]) == (3, "fast", True, 2)
    assert torch.load(run / "tabletop" / "model_1.pt", weights_only=False)["iter"] == 1
    # a run made with the paper's physics resumes with it; an option given again wins
    (run / "run.json").write_text(json.dumps(dict(saved, physics="paper", seed=5)))
    args = parse_args(["--run-dir", str(run), "--resume"])
    assert (args.physics, args.seed, args.preset, args.num_envs) == ("paper", 5, "geotact-tabletop", 2)
    assert parse_args(["--run-dir", str(run), "--resume", "--seed", "0"]).seed == 0
    assert parse_args(["--preset", "geotact-tabletop"]).seed == 0  # no resume: the defaults


def test_a_privileged_critic_trains_and_its_policy_still_reads_touch_only(tmp_path):
    run = _train(tmp_path, "privileged_critic=true", iterations=1, steps=3)
    saved = torch.load(run / "tabletop" / "model_0.pt", weights_only=False)
    assert saved["critic_state_dict"]["mlp.0.weight"].shape == (256, 170)  # 160 touch + 10 privileged
    assert saved["actor_state_dict"]["mlp.0.weight"].shape == (256, 160)
    policy = load_policy(str(run / "tabletop" / "model_0.pt"))
    assert policy(torch.zeros(3, 160)).shape == (3, 4)


def test_trained_checkpoint_drives_evaluate_and_the_gym_view(tmp_path):
    import gymnasium as gym

    import geodem_rl  # noqa: F401  (registers the gym id)
    from geodem_rl.evaluate import main as evaluate_main

    run = _train(tmp_path, iterations=1)
    ckpt = run / "tabletop" / "model_0.pt"
    assert evaluate_main(["--method", "checkpoint", "--checkpoint", str(ckpt), "--objects", "cube", "--trials", "2",
                          "--num-envs", "2", "--json", str(tmp_path / "e.json")]) == 0
    policy = load_policy(str(ckpt))
    env = gym.make("geodem/Retrieval-v0", mode="tabletop", object="cube", seed=3)
    obs, _ = env.reset(seed=3)
    for _ in range(100):
        action = policy(torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0))[0].numpy().astype(np.int64)
        assert env.action_space.contains(action)
        obs, reward, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    assert terminated or truncated
    with pytest.raises(ValueError, match="does not exist"):
        load_policy(str(tmp_path / "missing.pt"))


def test_an_exported_policy_acts_and_fine_tunes_like_its_checkpoint(tmp_path):
    """The committed form of a policy: weights without the optimiser state, the same arg-max actions,
    and a fine-tuning start (``--init-from``) whose first weights are the export's."""
    from geodem_rl.policy import main as policy_main
    from geodem_rl.train import main as train_main

    run = _train(tmp_path, iterations=1)
    ckpt = run / "tabletop" / "model_0.pt"
    out = tmp_path / "policies" / "cube.pt"
    assert policy_main(["export", str(ckpt), str(out)]) == 0
    saved, full = torch.load(out, weights_only=False), torch.load(ckpt, weights_only=False)
    assert "optimizer_state_dict" not in saved and "optimizer_state_dict" in full
    assert out.stat().st_size < 0.5 * ckpt.stat().st_size
    assert saved["infos"]["exported_from"] == "model_0.pt" and saved["infos"]["obs_dim"] == 160
    obs = torch.randn(64, 160, generator=torch.Generator().manual_seed(0))
    assert torch.equal(load_policy(str(out))(obs), load_policy(str(ckpt))(obs))
    # fine-tuning from the export starts from its weights: with a learning rate of 0 they stay
    ft = tmp_path / "ft"
    assert train_main(["--preset", "geotact-tabletop", "--objects", "cube", "--num-envs", "2", "--iterations", "1",
                       "--run-dir", str(ft), "--init-from", str(out), "--ppo", "num_steps_per_env=2",
                       "learning_rate=0", "schedule=fixed"]) == 0
    tuned = torch.load(ft / "tabletop" / "model_0.pt", weights_only=False)
    for key, w in saved["actor_state_dict"].items():
        if "normalizer" not in key:  # the observation statistics go on counting
            assert torch.equal(tuned["actor_state_dict"][key], w), key
    assert policy_main(["export", str(tmp_path / "missing.pt"), str(out)]) == 2


def test_running_success_and_training_curve_plot(tmp_path):
    from geodem_rl.plots import main as plots_main
    from geodem_rl.plots import running_success

    s = np.array([0, 1, 1, 0, 1], dtype=float)
    assert running_success(s, 2).tolist() == [0.0, 0.5, 1.0, 0.5, 0.5]
    rng = np.random.default_rng(0)
    for seed in range(2):
        d = tmp_path / f"s{seed}"
        d.mkdir()
        with (d / "episodes.csv").open("w") as f:
            f.write("phase,env_steps,success,length\n")
            for k in range(400):
                phase = "tabletop" if k < 200 else "granular"
                f.write(f"{phase},{10 * (k + 1)},{int(rng.random() < k / 400)},5\n")
    out = tmp_path / "curve.png"
    assert plots_main(["curve", str(tmp_path / "s0"), str(tmp_path / "s1"), "--window", "50", "--out", str(out)]) == 0
    from PIL import Image

    img = np.asarray(Image.open(out).convert("L"), dtype=float)
    assert img.std() > 10  # not a blank canvas
    assert plots_main(["curve", str(tmp_path / "missing")]) == 2
    # a second setting beside the first: one more line of another colour than the first alone
    both = tmp_path / "both.png"
    assert plots_main(["curve", str(tmp_path / "s0"), "--versus", str(tmp_path / "s1"), "--versus-label", "other",
                       "--window", "50", "--out", str(both)]) == 0
    alone = tmp_path / "alone.png"
    assert plots_main(["curve", str(tmp_path / "s0"), "--window", "50", "--out", str(alone)]) == 0

    def orange(path):  # matplotlib's second colour, C1 (255, 127, 14)
        rgb = np.asarray(Image.open(path).convert("RGB"), dtype=float)
        return int((np.abs(rgb - [255, 127, 14]).sum(-1) < 60).sum())

    assert orange(both) > orange(alone) + 200
    assert plots_main(["curve", str(tmp_path / "s0"), "--versus", str(tmp_path / "missing")]) == 2


def test_pretraining_comes_first_and_fine_tuning_counts_on(tmp_path):
    """A curriculum run in two commands (tabletop run, then --init-from its checkpoint) is drawn as
    one: the pre-training episodes up to the checkpoint, then the fine-tuning's with its env steps
    offset, and the switch marked where the phases meet."""
    from geodem_rl.plots import plot_curve, prepend_pretraining, read_episodes

    def write(d, rows):
        d.mkdir()
        (d / "episodes.csv").write_text("phase,env_steps,success,length\n"
                                        + "".join(f"{p},{n},{s},3\n" for p, n, s in rows))

    write(tmp_path / "tab", [("tabletop", 10, 0), ("tabletop", 20, 1), ("tabletop", 35, 1), ("tabletop", 50, 0)])
    write(tmp_path / "ft", [("granular", 4, 0), ("granular", 9, 1)])
    joined = prepend_pretraining(read_episodes(tmp_path / "ft"), read_episodes(tmp_path / "tab"), upto_env_steps=35)
    assert joined["env_steps"].tolist() == [10, 20, 35, 39, 44]
    assert joined["phase"].tolist() == ["tabletop"] * 3 + ["granular"] * 2
    assert joined["success"].tolist() == [0, 1, 1, 0, 1]
    summary = plot_curve([str(tmp_path / "ft")], str(tmp_path / "c.png"), window=2, pretrained=str(tmp_path / "tab"),
                         pretrained_env_steps=35)
    assert summary["switch_env_steps"] == 35 and summary["env_steps"] == 44
    assert summary["final_mean"] == 0.5


def test_curve_of_seeds_of_unequal_length_keeps_the_longer_ones(tmp_path):
    """Seeds that have trained for different env steps: the mean ± std ends where the shortest ends,
    and each longer seed is drawn on to its own end (its running success there is in the summary)."""
    from PIL import Image

    from geodem_rl.plots import plot_curve

    for name, n in (("long", 300), ("short", 100)):
        d = tmp_path / name
        d.mkdir()
        rows = (f"granular,{10 * (k + 1)},{int(k >= 150 and k % 5 > 0)},5\n" for k in range(n))
        (d / "episodes.csv").write_text("phase,env_steps,success,length\n" + "".join(rows))
    out = tmp_path / "c.png"
    summary = plot_curve([str(tmp_path / "long"), str(tmp_path / "short")], str(out), window=50)
    assert summary["env_steps"] == 1000 and summary["final_mean"] == 0.0  # both still failing at 1000
    assert summary["run_env_steps"] == [3000, 1000]
    assert summary["run_finals"] == [0.8, 0.0]  # the long seed succeeds 4 in 5 from episode 150 on
    # the long seed's thin line (matplotlib's C0, blue) reaches the right of the axes, above the legend
    rgb = np.asarray(Image.open(out).convert("RGB"), dtype=float)
    h, w = rgb.shape[:2]
    top_right = rgb[: h // 2, int(0.75 * w):]
    assert ((top_right[..., 2] - top_right[..., 0]) > 50).sum() > 20


def test_mirror_swaps_the_fingers_like_the_reflected_scene():
    """The mirror image of a reading equals what the reflected world (y → −y about the gripper's
    line, yaw → −yaw) reads: finger frames of a real scene, a contact point and force on the left
    finger seen as on the right one; mirroring twice is the identity; dy and dθ flip."""
    import geodem
    from geodem.config import GripperConfig, ObjectConfig

    from geodem_rl.policy import mirror_actions, mirror_augment, mirror_observations

    cfg = geodem.SceneConfig(bed=geodem.BedConfig(count=0, container_x_m=0.4, container_y_m=0.4),
                             objects=ObjectConfig(shapes=("cube",)), gripper=GripperConfig(enabled=True),
                             sim=geodem.SimConfig(num_envs=2))
    scene = geodem.Scene(cfg, progress=False)
    y0, yaw = 0.2, 0.35
    scene.set_gripper([0], (0.15, y0 + 0.01, 0.02), yaw=yaw, opening=0.1)
    scene.set_gripper([1], (0.15, y0 - 0.01, 0.02), yaw=-yaw, opening=0.1)  # its mirror image
    origins, axes = scene.finger_frames()
    reflect = np.diag([1.0, -1.0, 1.0])
    q = np.array([0.17, y0 + 0.07, 0.05])  # a contact point near the left finger of env 0, and its force
    f = np.array([-2.0, -3.0, 0.5])
    q_m = reflect @ (q - [0, y0, 0]) + [0, y0, 0]
    p_left, f_left = axes[0, 0] @ (q - origins[0, 0]), axes[0, 0] @ f
    p_right_m, f_right_m = axes[1, 1] @ (q_m - origins[1, 1]), axes[1, 1] @ (reflect @ f)
    entry = torch.zeros(1, 10, 16)
    entry[0, 0, 0:3] = torch.tensor(p_left, dtype=torch.float32)
    entry[0, 0, 3:6] = torch.tensor(f_left, dtype=torch.float32)
    entry[0, 0, 12:16] = torch.tensor([1.0, 1.0, -1.0, 0.0])  # the previous action: dx +1, dy +1, dθ −1
    mirrored = mirror_observations(entry.reshape(1, 160)).reshape(1, 10, 16)
    assert torch.allclose(mirrored[0, 0, 6:9], torch.tensor(p_right_m, dtype=torch.float32), atol=1e-6)
    assert torch.allclose(mirrored[0, 0, 9:12], torch.tensor(f_right_m, dtype=torch.float32), atol=1e-6)
    assert (mirrored[0, 0, 0:6] == 0).all() and mirrored[0, 0, 12:16].tolist() == [1.0, -1.0, 1.0, 0.0]
    obs = torch.randn(5, 160)
    assert torch.equal(mirror_observations(mirror_observations(obs)), obs)
    acts = torch.tensor([[0.0, 0.0, 2.0, 1.0], [2.0, 1.0, 0.0, 0.0]])
    assert mirror_actions(acts).tolist() == [[0.0, 2.0, 0.0, 1.0], [2.0, 1.0, 2.0, 0.0]]
    both, both_acts = mirror_augment(None, TensorDict({"policy": obs, "critic": obs}, batch_size=[5]),
                                     acts[:1].repeat(5, 1))
    assert both.batch_size[0] == 10 and torch.equal(both["critic"][5:], mirror_observations(obs))
    assert torch.equal(both_acts[5:], mirror_actions(acts[:1].repeat(5, 1)))


def test_reward_scale_multiplies_what_ppo_learns_from_and_bad_scales_are_refused(capsys):
    from geodem_rl.train import main, scale_rewards

    class Env:
        def step(self, actions):
            return ("obs", torch.tensor([800.0, -2.5]), torch.tensor([True, False]),
                    {"success": torch.tensor([1.0, 0.0])})

    env = Env()
    scale_rewards(env, 0.01)
    obs, rew, done, extras = env.step(None)
    assert torch.allclose(rew, torch.tensor([8.0, -0.025]))
    assert extras["success"].tolist() == [1.0, 0.0]  # the episode statistics keep the task's units
    for bad in ("0", "-1", "nan", "inf"):
        assert main(["--preset", "geotact-tabletop", "--objects", "cube", "--ppo", f"reward_scale={bad}"]) == 2
        assert "reward_scale" in capsys.readouterr().err


def test_fewer_transitions_than_mini_batches_are_refused(capsys, tmp_path):
    """1 env × 2 steps cannot fill 4 mini-batches (PPO crashed on the empty batch)."""
    from geodem_rl.train import main

    args = ["--preset", "geotact-tabletop", "--objects", "cube", "--num-envs", "1", "--run-dir", str(tmp_path)]
    assert main(args + ["--ppo", "num_steps_per_env=2"]) == 2
    err = capsys.readouterr().err
    assert "1 × 2 = 2 transitions per iteration (tabletop) is out of range" in err and "num_mini_batches = 4" in err


def test_ppo_switches_take_yes_and_no_words_and_refuse_others():
    from geodem_rl.train import _ppo_overrides

    assert _ppo_overrides(["obs_normalization=off", "mirror_augmentation=Yes", "privileged_critic=1"]) == {
        "obs_normalization": False, "mirror_augmentation": True, "privileged_critic": True}
    with pytest.raises(ValueError,
                       match="obs_normalization is a switch: allowed 1, true, yes, on or 0, false, no, off"):
        _ppo_overrides(["obs_normalization=ture"])  # was silently False


def test_resume_merges_new_ppo_overrides_into_the_saved_ones(tmp_path):
    """``--resume --ppo K=V`` keeps the killed run's other overrides (it used to drop them all)."""
    from geodem_rl.train import _ppo_overrides, parse_args

    run = tmp_path / "run"
    run.mkdir()
    saved = {"preset": "geotact-tabletop", "ppo": {"num_steps_per_env": 6, "obs_normalization": False}}
    (run / "run.json").write_text(json.dumps(saved))
    args = parse_args(["--run-dir", str(run), "--resume", "--ppo", "num_steps_per_env=4", "learning_rate=0.002"])
    assert args.preset == "geotact-tabletop"
    assert _ppo_overrides(args.ppo) == {"num_steps_per_env": 4, "obs_normalization": False, "learning_rate": 0.002}
    assert _ppo_overrides(parse_args(["--run-dir", str(run), "--resume"]).ppo) == saved["ppo"]


def test_train_help_shows_every_default_of_the_main_job_and_of_a_preset(capsys):
    from geodem_rl.train import main

    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    for flag, shown in [("--num-envs", "(default 32 / 64)"), ("--beads", "(default 1500 / 4000)"),
                        ("--run-dir", "(default runs/main / runs/PRESET)"), ("--iterations", "default 2 / 100)"),
                        ("--eval-trials", "(default 20 / 0; 0: none)"), ("--seed", "(default 0)")]:
        assert shown in text.split(flag, 2)[-1].split(" --", 1)[0], flag  # in that flag's own help


def test_the_action_classes_are_defined_once():
    from geodem_rl import env, gym_env, sensing

    assert NVEC is sensing.ACTION_NVEC is env.ACTION_NVEC is gym_env.ACTION_NVEC
    assert sensing.ENTRY == 12 + len(NVEC)  # two fingers' point and force, then the previous action


def test_a_training_runs_bed_bank_size_is_an_option_it_keeps_on_resume(capsys, tmp_path):
    """`--beds-per-object` sizes the granular bank a run trains on (its starts); run.json keeps it, and
    runs from before the option resume with the task's 8."""
    from geodem_rl.config import TaskConfig, scene_config
    from geodem_rl.train import _task_config, main, parse_args, plan

    args = parse_args(["--preset", "geotact-granular", "--beds-per-object", "32", "--objects", "cube,ball"])
    cfg = _task_config(plan(args)[0], args, args.seed)
    assert cfg.beds_per_object == 32 and scene_config(cfg).bed.bank_size == 64
    run = tmp_path / "run"
    run.mkdir()
    (run / "run.json").write_text(json.dumps({"preset": "geotact-granular", "objects": "cube", "beds_per_object": 24}))
    assert parse_args(["--run-dir", str(run), "--resume"]).beds_per_object == 24
    (run / "run.json").write_text(json.dumps({"preset": "geotact-granular", "objects": "cube"}))
    old = parse_args(["--run-dir", str(run), "--resume"])
    assert _task_config(plan(old)[0], old, 0).beds_per_object == TaskConfig().beds_per_object == 8
    assert main(["--preset", "geotact-granular", "--objects", "cube", "--beds-per-object", "0"]) == 2
    assert "beds_per_object = 0 is out of range: allowed an integer >= 1" in capsys.readouterr().err
