"""The retrieval task: action/observation layout, reward, filter and noise, episode ends, partial
resets, the gymnasium view, a scripted grasp on the table, baselines and the evaluation CLI."""

import dataclasses
import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

import geodem_rl  # noqa: F401  (registers geodem/Retrieval-v0)
from geodem.errors import ConfigError
from geodem_rl.baselines import A2G, Oracle
from geodem.layout import EpisodeLayout
from geodem.shapes import quat_rotate
from geodem_rl.config import TaskConfig, parse_objects, scene_config
from geodem_rl.env import RetrievalEnv
from geodem_rl.sensing import ENTRY, History, filter_contacts, make_entry

NOOP = [1.0, 1.0, 1.0, 0.0]


@pytest.fixture(scope="module")
def table():
    return RetrievalEnv(TaskConfig(mode="tabletop", objects=("cube",), num_envs=3, seed=0), progress=False)


# ------------------------------------------------------------------------------------------------
# Pure pieces


def test_object_grammar():
    assert parse_objects("train")[0] == "cube" and len(parse_objects("train")) == 7
    assert len(parse_objects("unseen")) == 6 and len(parse_objects("all")) == 13
    assert parse_objects("cube, ball") == ("cube", "ball")
    with pytest.raises(ConfigError, match="objects"):
        parse_objects("cube,teapot")


def test_filter_keeps_only_contacts_above_the_threshold_and_noise_never_fakes_one():
    point = torch.tensor([[[0.01, 0.02, 0.03], [0.04, 0.05, 0.06]]])
    force = torch.tensor([[[3.0, 4.0, 0.0], [0.0, 1.0, 0.0]]])  # |f| = 5 and 1
    net = torch.tensor([[[0.0, 0.0, 0.5], [0.0, 6.0, 0.0]]])
    p, f = filter_contacts(point, force, net, 2.0, "grouped")
    assert torch.equal(f[0, 0], force[0, 0]) and torch.equal(p[0, 0], point[0, 0])
    assert torch.equal(f[0, 1], torch.zeros(3)) and torch.equal(p[0, 1], torch.zeros(3))
    p, f = filter_contacts(point, force, net, 2.0, "net")  # the net force decides and is reported
    assert torch.equal(f[0, 0], torch.zeros(3)) and torch.equal(f[0, 1], net[0, 1])
    gen = torch.Generator().manual_seed(0)
    pts = point.expand(2000, 2, 3)
    p, f = filter_contacts(pts, force.expand(2000, 2, 3), net.expand(2000, 2, 3), 2.0, "grouped", 0.01, 0.2, gen)
    assert torch.equal(f[:, 1], torch.zeros(2000, 3))  # no contact stays exactly zero
    dp, df = p[:, 0] - point[0, 0], f[:, 0] - force[0, 0]
    assert dp.abs().max() <= 0.01 and dp.abs().max() > 0.009  # U[-1 cm, 1 cm]
    assert df.abs().max() <= 0.2 + 1e-6 and df.abs().max() > 0.18 and abs(float(df.mean())) < 0.01


def test_history_is_newest_first_and_entries_are_laid_out_as_documented():
    h = History(2, 3)
    p = torch.arange(12.0).reshape(2, 2, 3)
    f = -p
    a = torch.tensor([[1.0, 0.0, -1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    e1 = make_entry(p, f, a)
    assert e1.shape == (2, ENTRY)
    assert torch.equal(e1[0], torch.tensor([0, 1, 2, -0, -1, -2, 3, 4, 5, -3, -4, -5, 1, 0, -1, 0],
                                           dtype=torch.float32))
    h.push(torch.tensor([0, 1]), e1)
    h.push(torch.tensor([1]), e1[1:] + 100)
    flat = h.flat()
    assert flat.shape == (2, 3 * ENTRY)
    assert torch.equal(flat[0, :ENTRY], e1[0]) and torch.equal(flat[0, ENTRY:], torch.zeros(2 * ENTRY))
    assert torch.equal(flat[1, :ENTRY], e1[1] + 100) and torch.equal(flat[1, ENTRY:2 * ENTRY], e1[1])


def test_bad_task_config_names_the_field():
    with pytest.raises(ConfigError, match="mode"):
        RetrievalEnv(TaskConfig(mode="sand"))
    with pytest.raises(ConfigError, match="physics"):
        RetrievalEnv(TaskConfig(physics="slow"))
    with pytest.raises(ConfigError, match="num_envs"):
        RetrievalEnv(TaskConfig(num_envs=0))
    with pytest.raises(ConfigError, match="force_noise_n"):
        RetrievalEnv(TaskConfig(force_noise_n=-1.0))
    with pytest.raises(ConfigError, match="layout.pose"):
        RetrievalEnv(TaskConfig(layout=EpisodeLayout(pose="upright")))
    with pytest.raises(ConfigError, match="layout.pose.*granular"):  # the bed would not bury a standing can
        RetrievalEnv(TaskConfig(mode="granular", layout=EpisodeLayout(pose="largest-face")))
    with pytest.raises(ConfigError, match="object_rolling_friction"):
        RetrievalEnv(TaskConfig(object_rolling_friction=-0.1))
    for bad in (0.0, -0.1, float("nan"), 0.6):
        with pytest.raises(ConfigError, match=r"travel_speed_m_s.*\(0, 0.5\]"):
            RetrievalEnv(TaskConfig(travel_speed_m_s=bad))
        with pytest.raises(ConfigError, match=r"closing_speed_m_s.*\(0, 0.5\]"):
            RetrievalEnv(TaskConfig(closing_speed_m_s=bad))
    for bad in (-1, 1.5, True):
        with pytest.raises(ConfigError, match="draw_seed.*integer >= 0"):
            RetrievalEnv(TaskConfig(draw_seed=bad))


def test_draw_seed_sets_the_layouts_and_leaves_the_scene_seed():
    def layouts(**kw):
        env = RetrievalEnv(TaskConfig(objects=("cube", "ball"), num_envs=3, **kw), progress=False)
        return env.scene.config.sim.seed, np.round(env.scene.object_state()["x"][:, :2], 6).tolist()

    seed_kept, drawn = layouts(seed=0, draw_seed=7)
    assert seed_kept == 0  # the scene (and bed bank) keep `seed`
    assert drawn == layouts(seed=7)[1]  # the layouts follow draw_seed, not seed 0


# ------------------------------------------------------------------------------------------------
# The batched env on the table


def test_vecenv_contract_and_first_observation(table):
    assert table.num_envs == 3 and table.num_actions == 4 and table.max_episode_length == 100
    obs = table.get_observations()
    assert set(obs.keys()) == {"policy", "critic"} and obs["policy"].shape == (3, 160)
    first = obs["policy"][:, :ENTRY]
    # the approach stopped at a pushing contact: some finger reads a force, the previous action was
    # "forward", and older entries are zeros
    assert (first[:, 3:6].norm(dim=1) + first[:, 9:12].norm(dim=1) > 0).all()
    assert torch.equal(first[:, 12:16], torch.tensor([[1.0, 0, 0, 0]] * 3))
    assert torch.equal(obs["policy"][:, ENTRY:], torch.zeros(3, 160 - ENTRY))
    assert table.total_misses == 0


def test_a_privileged_critic_sees_where_the_object_lies_in_the_gripper_frame():
    """The critic's copy of the observation ends with the true state in the gripper frame (x
    forward, y towards finger 0); the policy's is unchanged. Gripper turned 90° (forward = world
    +y, finger 0 towards world −x); the state of the scene reflected about the gripper's start line
    is the mirror image of the state (geodem_rl.policy.mirror_observations)."""
    from geodem_rl.policy import mirror_observations
    from geodem_rl.sensing import PRIVILEGED

    env = RetrievalEnv(TaskConfig(mode="tabletop", objects=("cube",), num_envs=2, seed=0, privileged_critic=True),
                       progress=False)
    sc, g = env.scene, env.scene.config.gripper
    y0, yaw = 0.2, 0.35
    sc.set_gripper([0], (0.15, y0 + 0.01, 0.015), yaw=math.pi / 2, opening=0.1)
    sc.set_object([0], "cube", (0.15 - 0.03, y0 + 0.01 + 0.05, 0.03), velocity=(0.0, 0.2, 0.0))
    obs = env.get_observations()
    assert obs["policy"].shape == (2, 160) and obs["critic"].shape == (2, 160 + len(PRIVILEGED))
    assert torch.equal(obs["critic"][:, :160], obs["policy"])
    priv = dict(zip(PRIVILEGED, obs["critic"][0, 160:].tolist()))
    local, rc = sc._clumps["cube"], sc.config.objects.sphere_radius_m
    assert priv["u"] == pytest.approx(0.05, abs=1e-6) and priv["v"] == pytest.approx(0.03, abs=1e-6)
    assert priv["z"] == pytest.approx(0.03, abs=1e-6) and priv["vel_u"] == pytest.approx(0.2, abs=1e-6)
    assert priv["v_min"] == pytest.approx(0.03 - local[:, 0].max() - rc, abs=1e-6)  # v runs along world −x
    assert priv["u_max"] == pytest.approx(0.05 + local[:, 1].max() + rc, abs=1e-6)
    assert priv["half_gap"] == pytest.approx(0.05 - g.finger_radius_m, abs=1e-6)
    # env 0 at yaw, env 1 its reflection about y = y0 (the cube at rest is its own mirror image)
    sc.set_gripper([0], (0.15, y0 + 0.01, 0.015), yaw=yaw, opening=0.1)
    sc.set_gripper([1], (0.15, y0 - 0.01, 0.015), yaw=-yaw, opening=0.1)
    sc.set_object([0], "cube", (0.2, y0 + 0.04, 0.03), velocity=(0.01, 0.03, 0.0))
    sc.set_object([1], "cube", (0.2, y0 - 0.04, 0.03), velocity=(0.01, -0.03, 0.0))
    crit = env.get_observations()["critic"]
    assert torch.allclose(mirror_observations(crit[:1])[:, 160:], crit[1:, 160:], atol=1e-5)
    assert torch.equal(mirror_observations(mirror_observations(crit)), crit)


def test_bad_actions_are_rejected(table):
    for bad, field in (([[3.0, 1, 1, 0]] * 3, "dx"), ([[1.0, 1, 1, 2]] * 3, "G"), ([[1.0, 0.5, 1, 0]] * 3, "dy"),
                       ([[float("nan"), 1, 1, 0]] * 3, "NaN")):
        with pytest.raises(ConfigError, match=field):
            table.step(torch.tensor(bad))
    with pytest.raises(ConfigError, match="shape"):
        table.step(torch.ones(2, 4))


def test_reward_follows_the_distance_formula_and_moves_are_1_cm(table):
    table.reset()
    gp0 = table.scene.gripper_state()["pos"][:, :2].copy()
    d0 = table.prev_dist.clone()
    _, rew, done, _ = table.step(torch.tensor([[0.0, 1, 1, 0], [1.0, 2, 1, 0], NOOP]))
    gp1 = table.scene.gripper_state()["pos"][:, :2]
    np.testing.assert_allclose(gp1 - gp0, [[-0.01, 0.0], [0.0, 0.01], [0.0, 0.0]], atol=1e-5)  # f32 sums
    d1 = torch.from_numpy(np.linalg.norm(gp1 - table.scene.object_state()["x"][:, :2], axis=1)).float()
    expected = 20.0 * (1.0 / (d1 + 0.1) - 1.0 / (d0 + 0.1))
    torch.testing.assert_close(rew, expected, atol=1e-4, rtol=1e-4)
    assert not done.any()
    obs = table.get_observations()["policy"]
    assert torch.equal(obs[:, 12:16], torch.tensor([[-1.0, 0, 0, 0], [0.0, 1, 0, 0], [0.0, 0, 0, 0]]))
    # the 15° rotation: yaw changes by exactly one step
    yaw0 = table.scene.gripper_state()["yaw"].copy()
    table.step(torch.tensor([[1.0, 1, 2, 0], [1.0, 1, 0, 0], NOOP]))
    np.testing.assert_allclose(table.scene.gripper_state()["yaw"] - yaw0, [math.radians(15), -math.radians(15), 0],
                               atol=1e-5)


def test_episode_ends_on_100_steps_with_time_out(table):
    table.reset()
    table.episode_length_buf[:] = 98
    _, _, done, extras = table.step(torch.tensor([NOOP] * 3))
    assert not done.any()
    _, rew, done, extras = table.step(torch.tensor([NOOP] * 3))
    assert done.all() and extras["time_outs"].all()
    ep = extras["episode"]
    assert torch.equal(ep["length"], torch.full((3,), 100.0)) and torch.equal(ep["success"], torch.zeros(3))
    assert (table.episode_length_buf == 0).all()  # reset themselves


def test_scripted_grasp_of_a_known_object_succeeds_and_partial_reset_leaves_others(table):
    """Drive env 0 straight to its (known) object and grasp: success, +800 bonus, episode over; the
    other envs, which held still, are not reset and keep their state."""
    table.reset()
    sc = table.scene
    before = {k: v.copy() for k, v in sc.object_state().items()}
    gr_before = sc.gripper_state()["pos"].copy()
    lengths_before = table.episode_length_buf.clone()
    # back off 3 cm (the left or right finger touches the object), slide sideways, then forward
    for _ in range(3):
        table.step(torch.tensor([[0.0, 1, 1, 0], NOOP, NOOP]))
    for axis in (1, 0):
        for _ in range(12):
            d = sc.object_state()["x"][0, axis] - sc.gripper_state()["pos"][0, axis]
            if abs(d) < 0.006:
                break
            a = [1.0, 1.0, 1.0, 0.0]
            a[axis] += np.sign(d)
            table.step(torch.tensor([a, NOOP, NOOP]))
    _, rew, done, extras = table.step(torch.tensor([[1.0, 1, 1, 1], NOOP, NOOP]))
    assert done.tolist() == [True, False, False]
    assert bool(extras["success"][0]) and rew[0] > 790
    assert not extras["time_outs"][0]
    assert float(extras["episode"]["grasp_attempted"][0]) == 1.0
    # the others held still through every step (a no-op holds the gripper), nothing reset them
    np.testing.assert_allclose(sc.gripper_state()["pos"][1:], gr_before[1:], atol=1e-6)
    # (their objects only coast a few mm after the approach's push; a reset would re-place them)
    np.testing.assert_allclose(sc.object_state()["x"][1:], before["x"][1:], atol=0.01)
    assert (table.episode_length_buf[1:] > lengths_before[1:]).all()
    assert table.episode_length_buf[0] == 0


def test_same_seed_same_episodes():
    a = RetrievalEnv(TaskConfig(mode="tabletop", objects=("cube", "ball"), num_envs=2, seed=3), progress=False)
    b = RetrievalEnv(TaskConfig(mode="tabletop", objects=("cube", "ball"), num_envs=2, seed=3), progress=False)
    acts = torch.tensor([[2.0, 1, 2, 0], [0.0, 2, 1, 0]])
    for _ in range(3):
        oa, ra, _, _ = a.step(acts)
        ob, rb, _, _ = b.step(acts)
        assert torch.equal(oa["policy"], ob["policy"]) and torch.equal(ra, rb)
    assert a.scene.object_names == b.scene.object_names


# ------------------------------------------------------------------------------------------------
# gymnasium view, baselines, CLI


def test_gym_view_passes_check_env():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("geodem/Retrieval-v0", mode="tabletop", object="cube", seed=0)
    assert env.action_space == gym.spaces.MultiDiscrete([3, 3, 3, 2])
    check_env(env.unwrapped, skip_render_check=True)
    o1, _ = env.reset(seed=5)
    o2, _ = env.reset(seed=5)
    np.testing.assert_array_equal(o1, o2)
    # without a seed the generators go on: each unseeded reset draws a new layout, and the stream
    # after a seeded reset is the same every time
    task = env.unwrapped.task

    def layout():
        return task.scene.object_state()["x"][0].copy()

    env.reset(seed=5)
    seeded = layout()
    env.reset()
    first = layout()
    env.reset()
    second = layout()
    assert not np.array_equal(first, seeded) and not np.array_equal(second, first)
    env.reset(seed=5)
    env.reset()
    np.testing.assert_array_equal(layout(), first)
    obs, rew, term, trunc, info = env.step(np.array([1, 1, 1, 1]))
    assert term and not trunc and "success" in info


def test_a2g_rotates_towards_the_contact_force_then_grasps():
    """A contact on the left finger whose force points straight back (−x in the gripper frame): the
    closing axis must turn onto the force line, +90° (6 steps of 15°, counter-clockwise so the right
    finger swings round in front), pivoting about the left finger (its centre stays put: the gripper
    centre ends 7.15 cm forward and 7.15 cm left), then grasp."""
    pol = A2G(1, opening_m=0.143, finger_length_m=0.12)
    obs = torch.zeros(1, 160)
    # left finger frame: x towards the right finger (−y of the gripper), y = z × x = −x of the gripper
    obs[0, 0:3] = torch.tensor([0.0, -0.014, 0.10])  # on the front of the finger
    obs[0, 3:6] = torch.tensor([0.0, 4.0, 0.0])  # pushes the finger backwards (−x of the gripper)
    actions = []
    for _ in range(20):
        a = pol(obs)
        actions.append(a[0].tolist())
        obs = torch.zeros(1, 160)
        if a[0, 3] == 1:
            break
    assert actions[-1] == [1, 1, 1, 1]
    assert sum(a[2] - 1 for a in actions) == 6 and all(a[2] == 2 for a in actions[:6])
    assert sum(a[0] - 1 for a in actions) * 0.01 == pytest.approx(0.0715, abs=0.006)
    assert sum(a[1] - 1 for a in actions) * 0.01 == pytest.approx(0.0715, abs=0.006)
    push = A2G(1, opening_m=0.143, finger_length_m=0.12, push_contacts=5)
    obs[0, 0:6] = torch.tensor([0.0, -0.014, 0.10, 0.0, 4.0, 0.0])
    assert [push(obs)[0].tolist() for _ in range(4)] == [[2, 1, 1, 0]] * 4  # pushes forward first
    assert push(obs)[0, 2] != 1  # fifth consecutive contact: starts aligning


def test_the_oracle_picks_the_smallest_turn_after_which_the_object_fits_between_the_fingers(table):
    """A 0.16 m × 0.04 m bar lying across the closing axis, 0.1 m ahead: the open fingers leave
    0.143 − 2·0.014 − 2·0.005 = 0.105 m; turned by 60° the bar still spans 0.115 m across, by 75°
    0.080 m, so the oracle turns 5 steps of 15°. A 0.05 m cube needs no turn; a 0.16 m × 0.13 m slab
    never fits, and the narrowest turn (90°: 0.13 m) is taken."""
    pol = Oracle(table)
    rc = pol.rc

    def box(length_v, width_u):
        u = np.linspace(0.1 - width_u / 2 + rc, 0.1 + width_u / 2 - rc, 5)
        v = np.linspace(-length_v / 2 + rc, length_v / 2 - rc, 17)
        return np.stack(np.meshgrid(u, v), -1).reshape(-1, 2)

    assert abs(pol._turn(box(0.16, 0.04))) == 5
    assert pol._turn(box(0.05, 0.05)) == 0
    assert abs(pol._turn(box(0.16, 0.13))) == 6


def test_the_oracle_retrieves_the_cube_on_the_table():
    """The privileged planner (``--method oracle``) backs off, centres the cube and grasps it."""
    from geodem_rl.evaluate import evaluate

    res = evaluate("oracle", "tabletop", "cube", trials=3, num_envs=3, progress=False)
    assert res["per_object"]["cube"] >= 2 / 3


def test_evaluate_cli_writes_json_and_markdown(tmp_path):
    from geodem_rl.evaluate import main

    out, md, replay = tmp_path / "r.json", tmp_path / "r.md", tmp_path / "r.html"
    assert main(["--method", "a2g", "--mode", "tabletop", "--objects", "cube", "--trials", "2", "--num-envs", "2",
                 "--json", str(out), "--markdown", str(md), "--replay", str(replay)]) == 0
    from geodem.viz import viewer_html

    page = replay.read_text()
    assert page.lstrip().lower().startswith("<!doctype html")
    assert len(page) > len(viewer_html()) + 5000  # the viewer plus the episode's scene and frames
    res = json.loads(out.read_text())
    assert res["method"] == "a2g" and res["mode"] == "tabletop" and res["trials_per_object"] == 2
    assert set(res["per_object"]) == {"cube"}
    rate = res["per_object"]["cube"]
    assert rate in (0.0, 0.5, 1.0) and res["average"] == rate  # 2 trials; one object: its rate is the average
    assert len(res["outcomes"]["cube"]) == 2 and res["outcomes"]["cube"].count("1") / 2 == rate  # trial by trial
    # no scene option given: the table's default scene, recorded as such
    assert (res["pose"], res["object_rolling_friction"], res["travel_speed_m_s"]) == ("largest-face", 0.1, 0.1)
    assert f"| a2g | {rate:.2f} | {rate:.2f} |" in md.read_text()  # the table shows the JSON's figures
    assert main(["--method", "checkpoint", "--objects", "cube"]) != 0  # no --checkpoint: a clear error


def test_a_noise_sweep_reports_each_level_and_its_table_is_the_first():
    from geodem_rl.evaluate import evaluate

    res = evaluate("a2g", "tabletop", "cube", trials=2, num_envs=2, noise_levels=[0.0, 3.0], progress=False)
    sweep = res["noise_sweep"]
    assert [p["force_noise_n"] for p in sweep] == [0.0, 3.0] and res["force_noise_n"] == 0.0
    assert res["per_object"] == sweep[0]["per_object"] and res["sim_errors"] == sweep[0]["sim_errors"]
    for p in sweep:
        assert p["per_object"]["cube"] in (0.0, 0.5, 1.0) and p["average"] == p["per_object"]["cube"]
        assert p["sim_errors"]["cube"] in (0, 1, 2)
        assert p["outcomes"]["cube"].count("1") / 2 == p["per_object"]["cube"]


def test_noise_levels_out_of_range_or_beside_the_sweep_are_refused(capsys):
    from geodem_rl.evaluate import evaluate, main

    for levels in ([], [1.0, -0.5], [float("nan")]):
        with pytest.raises(ValueError, match="noise_levels"):
            evaluate("a2g", "tabletop", "cube", trials=1, noise_levels=levels, progress=False)
    assert main(["--objects", "cube", "--trials", "1", "--noise-levels", "2", "-1"]) == 2
    assert "noise_levels" in capsys.readouterr().err
    assert main(["--objects", "cube", "--trials", "1", "--noise-sweep", "--noise-levels", "5"]) == 2
    assert "--noise-levels" in capsys.readouterr().err


def test_evaluate_resumes_a_partial_result(tmp_path):
    from geodem_rl.evaluate import main

    out = tmp_path / "r.json"
    args = ["--method", "a2g", "--mode", "tabletop", "--objects", "cube,ball", "--trials", "1", "--num-envs", "1",
            "--json", str(out)]
    # a run killed after its first object: 0.5 is no rate 1 trial can give, so it shows it was kept
    import geodem
    from geodem_rl.config import TABLETOP_THRESHOLD_N

    from geodem_rl.config import default_scene

    partial = {"method": "a2g", "mode": "tabletop", "physics": "fast", "trials_per_object": 1, "seed": 0,
               "force_noise_n": 0.2, "per_object": {"cube": 0.5}, "average": 0.5, "complete": False,
               "physics_version": geodem.PHYSICS_VERSION, "threshold_n": TABLETOP_THRESHOLD_N, "commit": "abc1234",
               **default_scene("tabletop")}
    out.write_text(json.dumps(dict(partial, sim_errors={"cube": 1})))
    assert main(args + ["--resume"]) == 0
    res = json.loads(out.read_text())
    assert res["per_object"]["cube"] == 0.5 and res["per_object"]["ball"] in (0.0, 1.0) and "complete" not in res
    # the trials a tripped guard ended: the kept object's count stays, the new one's is counted
    assert res["sim_errors"]["cube"] == 1 and res["sim_errors"]["ball"] in (0, 1)
    # where it came from: the engine's physics version, the threshold, the commit (and the partial's)
    assert (res["physics_version"], res["threshold_n"]) == (geodem.PHYSICS_VERSION, TABLETOP_THRESHOLD_N)
    assert res["resumed_from_commit"] == "abc1234" and "commit" in res
    out.write_text(json.dumps(dict(partial, physics_version=geodem.PHYSICS_VERSION - 1)))
    assert main(args + ["--resume"]) == 2  # made by another engine version: refused
    out.write_text(json.dumps(dict(partial, threshold_n=TABLETOP_THRESHOLD_N + 1)))
    assert main(args + ["--resume"]) == 2  # filtered at another force threshold: refused
    legacy = {k: v for k, v in partial.items() if k not in ("physics_version", "threshold_n")}
    out.write_text(json.dumps(legacy))
    assert main(args + ["--resume"]) == 2  # written before results recorded them: refused
    out.write_text(json.dumps(dict(partial, trials_per_object=3)))
    assert main(args + ["--resume"]) == 2  # other settings: refused, naming the field
    out.write_text(json.dumps(dict(partial, pose="stable")))
    assert main(args + ["--resume"]) == 2  # measured with the can lying: not this scene
    out.write_text(json.dumps(dict(partial, travel_speed_m_s=0.2)))
    assert main(args + ["--resume"]) == 2  # measured at another travel speed
    scene_free = {k: v for k, v in partial.items() if k not in default_scene("tabletop")}
    out.write_text(json.dumps(scene_free))
    assert main(args + ["--resume"]) == 2  # written before results recorded the scene: the plain scene, not this
    assert main(args[:-2] + ["--resume"]) == 2  # nothing to resume from


def test_a_checkpoint_result_names_its_weights_and_resumes_only_with_them(tmp_path, capsys):
    from geodem_rl.evaluate import main
    from geodem_rl.policy import actor_digest, export_policy

    policies = Path(__file__).resolve().parents[2] / "docs" / "policies"
    s0, s1 = (str(policies / f"geotact_tabletop_review_slow_reward_scale_s{k}.pt") for k in (0, 1))
    export_policy(s0, str(tmp_path / "e.pt"))
    assert actor_digest(str(tmp_path / "e.pt")) == actor_digest(s0) != actor_digest(s1)
    out = tmp_path / "r.json"
    out.write_text(json.dumps({"method": "checkpoint", "actor_sha256": actor_digest(s1), "complete": False}))
    assert main(["--method", "checkpoint", "--checkpoint", s0, "--objects", "cube", "--trials", "1",
                 "--json", str(out), "--resume"]) == 2  # another policy's partial: refused, naming the field
    assert "actor_sha256" in capsys.readouterr().err


def test_scene_options_stand_the_can_on_its_end_and_resist_its_rolling():
    assert scene_config(TaskConfig()).pairs.object_wall.rolling_friction == 0.0  # the reference default
    cfg = TaskConfig(mode="tabletop", objects=("tomato_soup_can",), num_envs=2, seed=0,
                     layout=EpisodeLayout(pose="largest-face"), object_rolling_friction=0.1)
    assert scene_config(cfg).pairs.object_wall.rolling_friction == 0.1
    env = RetrievalEnv(cfg, progress=False)  # placed, then pushed by the approach until the first contact
    for _ in range(3):
        env.step(torch.tensor([NOOP, NOOP]))
    st = env.scene.object_state()
    for e in range(2):
        axis = quat_rotate(st["q"][e], np.array([1.0, 0.0, 0.0]))  # the can's axis
        assert abs(axis[2]) > math.cos(math.radians(5.0)), f"env {e}: the can tipped over ({axis})"
        assert st["x"][e, 2] == pytest.approx(0.1005 / 2, abs=0.003)
    lying = RetrievalEnv(TaskConfig(mode="tabletop", objects=("tomato_soup_can",), num_envs=1, seed=0), progress=False)
    axis = quat_rotate(lying.scene.object_state()["q"][0], np.array([1.0, 0.0, 0.0]))
    assert abs(axis[2]) < 0.1  # TaskConfig's own default is the plain scene: it lies on its side


def test_the_clis_default_scene_is_the_table_review_scene_and_leaves_the_granular_scene_plain():
    """No scene option given: `train`'s tabletop phase, `evaluate` and the gym wrapper run the table's
    default scene (the can standing, rolling resistance 0.1, 0.1 m/s travel); a curriculum's granular
    phase keeps the stable pose at the preset's speed; an option given applies to every phase."""
    from geodem_rl.config import DEFAULT_SCENES, default_task
    from geodem_rl.train import _task_config, parse_args, plan

    def phases(argv):
        args = parse_args(argv)
        return {p.name: _task_config(p, args, 0) for p in plan(args)}

    cfgs = phases([])  # the main job: the geotact curriculum
    tab, gran = cfgs["tabletop"], cfgs["granular"]
    assert (tab.layout.pose, tab.object_rolling_friction, tab.travel_speed_m_s) == ("largest-face", 0.1, 0.1)
    assert (gran.layout.pose, gran.object_rolling_friction, gran.travel_speed_m_s) == ("stable", 0.0, None)
    assert scene_config(gran).gripper.travel_speed_m_s == 0.2  # the fast preset's
    given = phases(["--travel-speed", "0.3", "--object-rolling-friction", "0"])
    assert {n: (c.travel_speed_m_s, c.object_rolling_friction) for n, c in given.items()} == {
        "tabletop": (0.3, 0.0), "granular": (0.3, 0.0)}
    assert given["tabletop"].layout.pose == "largest-face"  # what was not given stays the default
    cfg = default_task("tabletop", objects=("ball",))
    assert (cfg.layout.pose, cfg.object_rolling_friction, cfg.travel_speed_m_s) == ("largest-face", 0.1, 0.1)
    assert default_task("tabletop", travel_speed_m_s=0.2).travel_speed_m_s == 0.2  # fields override the scene
    assert default_task("granular").layout.pose == DEFAULT_SCENES["granular"]["pose"] == "stable"
    import gymnasium as gym

    env = gym.make("geodem/Retrieval-v0", mode="tabletop", object="cube", seed=0)
    task = env.unwrapped.task.cfg
    assert (task.layout.pose, task.object_rolling_friction, task.travel_speed_m_s) == ("largest-face", 0.1, 0.1)
    env.close()


def test_travel_speed_sets_moves_and_rotation_and_a_slower_approach_launches_the_ball_less_far():
    """The approach pushes the ball along at the finger's speed until the first reading; at half the
    speed it leaves at about half the speed and, under the same rolling resistance, rolls much less
    far before it stops. Moves take twice the substeps."""
    fast = scene_config(TaskConfig()).gripper
    slow = scene_config(TaskConfig(travel_speed_m_s=0.1)).gripper
    assert (fast.travel_speed_m_s, slow.travel_speed_m_s) == (0.2, 0.1)
    assert slow.rotation_speed_rad_s == pytest.approx(fast.rotation_speed_rad_s / 2)
    assert fast.closing_speed_m_s == 0.1  # the fast preset's; --closing-speed sets it alone
    quick = scene_config(TaskConfig(closing_speed_m_s=0.2)).gripper
    assert quick == dataclasses.replace(fast, closing_speed_m_s=0.2)
    roll = {}
    for speed in (0.2, 0.1):
        cfg = TaskConfig(mode="tabletop", objects=("ball",), num_envs=6, seed=0, object_rolling_friction=0.1,
                         travel_speed_m_s=speed)
        env = RetrievalEnv(cfg, progress=False)  # placed, then pushed by the approach until the first contact
        assert env._unit_substeps == round(0.01 / speed / env._dt)
        st = env.scene.object_state()
        x0 = st["x"][:, :2].copy()
        assert np.median(np.linalg.norm(st["v"][:, :2], axis=1)) == pytest.approx(speed, rel=0.2)
        env.scene.step(int(1.5 / env._dt))  # 1.5 s: the pushed ball rolls to a stop
        st = env.scene.object_state()
        assert np.abs(st["v"]).max() < 1e-3
        roll[speed] = np.linalg.norm(st["x"][:, :2] - x0, axis=1).sum()
    assert roll[0.1] < 0.5 * roll[0.2], roll


def test_table_layouts_of_long_objects_start_clear_of_fingers_and_walls():
    env = RetrievalEnv(TaskConfig(mode="tabletop", objects=("l_shape",), num_envs=1, seed=0), progress=False)
    for _ in range(10):
        env._draw(0)
        assert env._placement_ok(0)
    x = env.scene.gripper_state()["pos"][0]
    env.scene.set_object([0], "l_shape", (x[0], x[1] + 0.0715, 0.03))  # through the left finger
    assert not env._placement_ok(0)


def test_a_tripped_guard_ends_only_that_episode(table):
    """A guard of one env (here: a finger inside the object) ends its episode as a failure; the other
    envs carry on."""
    table.reset()
    x = table.scene.object_state()["x"][1]
    table.scene.set_gripper([1], (x[0], x[1] - 0.0715, 0.015))  # the right finger inside the object
    lengths = table.episode_length_buf.clone()
    _, rew, done, extras = table.step(torch.tensor([NOOP, NOOP, NOOP]))
    assert done.tolist() == [False, True, False]
    assert float(extras["episode"]["sim_errors"][0]) == 1.0 and float(extras["episode"]["success"][0]) == 0.0
    assert (table.episode_length_buf[[0, 2]] == lengths[[0, 2]] + 1).all()


def test_a_guard_tripped_in_one_grasp_spares_the_grasps_beside_it(table):
    """Three envs grasp in the same step; env 1's finger starts inside its object. Envs 0 and 2,
    each with its cube centred between the fingers, still lift it."""
    from geodem.layout import object_rest_pose

    table.reset()
    sc = table.scene
    _, z = object_rest_pose(sc.shape("cube"), sc._clumps["cube"], sc.config.objects.sphere_radius_m, 0.0)
    for e in (0, 2):
        g = sc.gripper_state()["pos"][e]
        sc.set_object([e], "cube", (g[0], g[1], z))
    x = sc.object_state()["x"][1]
    sc.set_gripper([1], (x[0], x[1] - 0.0715, 0.015))  # the right finger inside the object
    _, rew, done, extras = table.step(torch.tensor([[1.0, 1, 1, 1]] * 3))
    assert done.tolist() == [True, True, True]
    assert extras["episode"]["sim_errors"].tolist() == [0.0, 1.0, 0.0]
    assert extras["success"].tolist() == [True, False, True]
    assert rew[0] > 790 and rew[2] > 790


def test_evaluation_counts_the_trials_a_tripped_guard_ended(table):
    """run_trials reports, per trial, whether the physics ended it (what the result JSONs count as
    ``sim_errors``): env 1's finger starts inside its object, the others grasp as usual."""
    from geodem_rl.evaluate import run_trials

    table.reset()
    x = table.scene.object_state()["x"][1]
    table.scene.set_gripper([1], (x[0], x[1] - 0.0715, 0.015))  # the right finger inside the object
    errors = []
    ok = run_trials(table, lambda obs: torch.tensor([[1.0, 1, 1, 1]] * 3), 3, sim_errors=errors)
    assert errors == [False, True, False] and not ok[1]


def test_the_table_has_no_walls_and_its_workspace_ends_at_the_tables_edge(table):
    """On the table (the paper's open-air tabletop) a finger may pass where the container's wall
    would be, up to TABLE_MARGIN_M beyond it; with walls (granular mode's container) the workspace
    is the container."""
    from dataclasses import replace
    from geodem_rl.config import scene_config
    from geodem_rl.env import _WALL_MARGIN_M, TABLE_MARGIN_M
    assert not table.scene.config.bed.walls
    g = table._g
    opening = g.max_opening_m
    y_wall = table._box[1] - 0.5 * opening  # gripper y that puts the left finger's centre on the container's wall
    assert table._inside(np.array([0.1, y_wall, 0.015]), 0.0, opening)
    m = g.finger_radius_m + _WALL_MARGIN_M
    assert table._inside(np.array([0.1, y_wall + TABLE_MARGIN_M - m - 1e-4, 0.015]), 0.0, opening)
    assert not table._inside(np.array([0.1, y_wall + TABLE_MARGIN_M - m + 1e-4, 0.015]), 0.0, opening)
    cfg = TaskConfig(mode="tabletop", objects=("cube",), num_envs=1, seed=0)
    base = scene_config(cfg)
    boxed = RetrievalEnv(replace(cfg, scene=replace(base, bed=replace(base.bed, walls=True))), progress=False)
    assert not boxed._inside(np.array([0.1, y_wall, 0.015]), 0.0, opening)
    assert boxed._inside(np.array([0.1, y_wall - m - 1e-4, 0.015]), 0.0, opening)


def test_reward_and_success_terms_follow_the_paper():
    """The distance reward is α (1/(d_t + 0.1) − 1/(d_{t−1} + 0.1)); a grasp succeeds when the object
    rose ≥ 8 cm and lies between the fingers (planar distance below half the opening)."""
    from geodem_rl.terms import distance_reward, lifted_between_fingers

    d, prev = torch.tensor([0.05, 0.30]), torch.tensor([0.10, 0.20])
    r = distance_reward(d, prev, 20.0)
    assert torch.allclose(r, torch.tensor([20 * (1 / 0.15 - 1 / 0.2), 20 * (1 / 0.4 - 1 / 0.3)]))
    assert r[0] > 0 > r[1]  # closer earns, farther costs
    ok = lifted_between_fingers([0.09, 0.079, 0.09], [[0.02, 0.0], [0.0, 0.0], [0.0, 0.03]],
                                [[0.0, 0.0]] * 3, [0.05, 0.05, 0.05])
    assert ok.tolist() == [True, False, False]  # risen and within 2.5 cm / not risen enough / outside
    assert TaskConfig().success_rise_m == 0.08 and TaskConfig().reward_offset_m == 0.1
    for bad in (0.0, -0.1, float("nan")):
        with pytest.raises(ConfigError, match="reward_offset_m"):
            RetrievalEnv(TaskConfig(reward_offset_m=bad))
