"""Teacher–student distillation (geodem_rl.distill): the fit, the DAgger collection and the checkpoints."""

import json

import torch

from geodem_rl.distill import collect, fit, main, make_models, save_checkpoint
from geodem_rl.policy import load_policy


def test_behaviour_cloning_fits_a_teacher_that_reads_the_observation():
    """Cross-entropy on the four heads recovers a teacher whose classes are a function of the
    observation (a wrong sign or a detached head would leave it at chance)."""
    gen = torch.Generator().manual_seed(0)
    obs = torch.randn(4000, 160, generator=gen)
    teacher = torch.stack([(obs[:, 0] > 0.5).float() + (obs[:, 0] > -0.5).float(),  # dx: 3 bands of one input
                           1.0 + torch.sign(obs[:, 7]),  # dy
                           (obs[:, 20] > 0).float() * 2.0,  # dθ: −15° or +15°
                           (obs[:, 33] > 1.0).float()], dim=1)  # grasp on a rare condition (~16 %)
    actor, _ = make_models(160)
    before = fit(actor, obs, teacher, epochs=0, mirror=False)
    after = fit(actor, obs, teacher, epochs=15, lr=3e-3, mirror=False)
    assert after["loss"] < 0.5
    assert min(after["accuracy"].values()) > 0.9
    assert after["accuracy"]["dx"] > before["accuracy"]["dx"] + 0.3


def test_collecting_labels_every_step_with_the_teacher_and_lets_the_student_act(tmp_path):
    """β = 1: the oracle acts and labels (it retrieves the cube); β = 0: the student acts in every
    step and the labels are still the teacher's. The checkpoint loads as PPO's do."""
    from geodem_rl.baselines import Oracle
    from geodem_rl.config import TaskConfig
    from geodem_rl.env import RetrievalEnv

    env = RetrievalEnv(TaskConfig(mode="tabletop", objects=("cube",), num_envs=2, seed=3), progress=False)
    teacher = Oracle(env)
    teacher.reset(torch.ones(2, dtype=torch.bool))
    obs, labels, stats = collect(env, teacher, 40)
    assert obs.shape == (80, env.num_obs) and labels.shape == (80, 4)
    assert stats["episodes"] >= 2 and stats["successes"] >= 1 and stats["student_steps"] == 0
    assert labels[:, 3].sum() == stats["episodes"]  # the oracle grasps once per episode, and that ends it

    actor, critic = make_models(env.num_obs)
    fit(actor, obs, labels, epochs=2)
    _, labels2, stats2 = collect(env, teacher, 5, student=actor, beta=0.0)
    assert stats2["student_steps"] == 10 and labels2.shape == (10, 4)
    path = tmp_path / "model_0.pt"
    save_checkpoint(path, actor, critic, 0, {})
    policy = load_policy(str(path), env)
    assert torch.equal(policy(obs[:16]), actor.eval()(_td(obs[:16])))


def _td(obs):
    from tensordict import TensorDict

    return TensorDict({"policy": obs}, batch_size=[obs.shape[0]])


def test_distill_cli_writes_rounds_that_ppo_fine_tunes(tmp_path):
    from geodem_rl.train import main as train_main

    run = tmp_path / "d"
    assert main(["--objects", "cube", "--num-envs", "2", "--rounds", "2", "--steps-per-round", "12", "--epochs", "2",
                 "--run-dir", str(run)]) == 0
    log = json.loads((run / "distill.json").read_text())
    assert [r["round"] for r in log] == [0, 1] and log[0]["beta"] == 1.0 and log[1]["beta"] == 0.5
    assert log[1]["samples"] == 2 * log[0]["samples"]  # everything gathered so far, in its mirror image too
    assert (run / "model_1.pt").is_file()
    # PPO fine-tuning, the critic alone for 2 iterations: the actor's layers stay the student's until then
    assert train_main(["--preset", "geotact-tabletop", "--objects", "cube", "--num-envs", "2", "--iterations", "3",
                       "--init-from", str(run / "model_1.pt"), "--run-dir", str(tmp_path / "ft"),
                       "--ppo", "num_steps_per_env=3", "save_interval=1", "critic_warmup_iterations=2"]) == 0

    def weights(path, part):
        return {k: v for k, v in torch.load(path, weights_only=False)[part].items() if k.startswith("mlp.")}

    student, ft = weights(run / "model_1.pt", "actor_state_dict"), tmp_path / "ft" / "tabletop"
    assert all(torch.equal(v, weights(ft / "model_1.pt", "actor_state_dict")[k]) for k, v in student.items())
    assert not all(torch.equal(v, weights(ft / "model_2.pt", "actor_state_dict")[k]) for k, v in student.items())
    critic = weights(run / "model_1.pt", "critic_state_dict")
    assert not all(torch.equal(v, weights(ft / "model_1.pt", "critic_state_dict")[k]) for k, v in critic.items())
    assert train_main(["--preset", "geotact-tabletop", "--objects", "cube", "--run-dir", str(tmp_path / "bad"),
                       "--ppo", "critic_warmup_iterations=-1"]) == 2
    assert main(["--rounds", "0", "--run-dir", str(run)]) == 2
    assert main(["--beta", "1.5", "--run-dir", str(run)]) == 2
