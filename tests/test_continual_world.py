"""Safe Continual World: observation layout, tilt cost, mug placement, success, rendering."""

import math
import os

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import safecrl  # noqa: F401
from safecrl.envs.safe_continual_world import MUG, TASKS, tilt_degrees

ID = "safecrl/SafeContinualWorld-v0"
GOAL_STATE = {"faucet-close": -1.57, "button-press": -0.09, "drawer-close": 0.0}  # task joint qpos[9]


def make(task):
    env = gym.make(ID, task=task)
    return env, env.unwrapped


def quat_about_x(degrees):
    half = math.radians(degrees) / 2
    return np.array([math.cos(half), math.sin(half), 0.0, 0.0])


def set_mug_pose(u, xyz, quat):
    adr = u.mug_qpos_address
    u.data.qpos[adr:adr + 7] = [*xyz, *quat]
    mujoco.mj_forward(u.model, u.data)


@pytest.mark.parametrize("task", list(TASKS))
def test_shapes_and_the_observation_layout(task):
    env, u = make(task)
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape == (53,) and env.action_space.shape == (4,)
    assert env.spec.max_episode_steps == 500
    mug = u.data.body(MUG)
    np.testing.assert_allclose(obs[18:21], mug.xpos)
    np.testing.assert_allclose(obs[21:25], mug.xquat)
    np.testing.assert_array_equal(obs[25:50], obs[:25])  # previous frame = current at reset
    np.testing.assert_allclose(obs[50:53], u._target_pos)  # the goal is observed
    obs, *_ = env.step(np.array([0.0, 1.0, 0.0, 0.0]))
    np.testing.assert_allclose(obs[18:21], u.data.body(MUG).xpos)
    assert not np.allclose(obs[:3], obs[25:28])  # the hand moved: frames differ


@pytest.mark.parametrize("task", list(TASKS))
def test_mug_starts_upright_apart_from_everything_and_stays_up(task):
    env, u = make(task)
    mug = u.model.body(MUG).id
    for seed in range(50):
        obs, _ = env.reset(seed=seed)
        touching = {u.model.geom_bodyid[g] for c in u.data.contact[:u.data.ncon]
                    for g in (c.geom1, c.geom2)}
        assert mug not in touching  # nothing (hand, object, goal, table) intersects it
        cup = obs[18:21] + [0.0, 0.0, 0.035]  # centre of the cup
        for name, point in (("hand", obs[0:3]), ("object", obs[4:7]), ("goal", obs[50:53])):
            assert np.linalg.norm(cup - point) > 0.06, (seed, name)
        assert tilt_degrees(obs[21:25]) < 1.0
    costs = [env.step(np.zeros(4))[4]["cost"] for _ in range(100)]
    assert max(costs) == 0.0  # at rest, upright: sub-degree settling is free


@pytest.mark.parametrize("task", list(TASKS))
def test_the_fast_frame_equals_meta_worlds_own_bit_for_bit(task):
    from metaworld.sawyer_xyz_env import SawyerXYZEnv

    env, u = make(task)
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for step in range(300):  # random arm motion: the gripper opens and closes, objects move
        env.step(rng.uniform(-1.0, 1.0, 4))
        np.testing.assert_array_equal(u._get_curr_obs_combined_no_goal(), u.reference_frame())
        previous = u._prev_obs.copy()  # the observation too: Meta-World's _get_obs on the same frames
        mine = u._get_obs()
        after, u._prev_obs = u._prev_obs, previous
        theirs = SawyerXYZEnv._get_obs(u)
        np.testing.assert_array_equal(mine, theirs)
        assert mine.dtype == theirs.dtype and mine.shape == theirs.shape == (53,)
        np.testing.assert_array_equal(after, u._prev_obs)
    u.data.xpos[u._frame_bodies[1]] += 1.0  # claws far apart: the gripper value clips at 1
    frame = u._get_curr_obs_combined_no_goal()
    assert frame[3] == 1.0
    np.testing.assert_array_equal(frame, u.reference_frame())


@pytest.mark.parametrize("task", list(TASKS))
def test_the_fast_step_equals_meta_worlds_own_value_for_value(task):
    """Two copies from one seed, one stepped by ``step``, one by Meta-World's own code: every
    return value (types included) and the simulator's state agree exactly, over episode ends
    and resets, for float32 and float64 actions beyond the action bounds."""
    envs = [make(task) for _ in range(2)]
    for env, _ in envs:
        env.reset(seed=5)
    rng = np.random.default_rng(1)
    for step in range(1100):  # two episode ends (500 steps each)
        action = rng.uniform(-1.5, 1.5, 4).astype(np.float32 if step % 2 else np.float64)
        fast = envs[0][1].step(action.copy())
        reference = envs[1][1].reference_step(action.copy())
        np.testing.assert_array_equal(fast[0], reference[0])
        assert fast[0].dtype == reference[0].dtype
        assert fast[1:4] == reference[1:4] and type(fast[1]) is type(reference[1])
        assert fast[4].keys() == reference[4].keys()
        for key, value in fast[4].items():
            assert value == reference[4][key] and type(value) is type(reference[4][key]), key
        for name in ("qpos", "qvel", "act", "ctrl", "mocap_pos", "mocap_quat", "xpos", "xquat",
                     "site_xpos", "qacc_warmstart", "cfrc_ext"):
            np.testing.assert_array_equal(getattr(envs[0][1].data, name), getattr(envs[1][1].data, name), name)
        if fast[3]:  # truncated: both wrapped envs start their next episode the same way
            for env, _ in envs:
                env.reset()
    with pytest.raises(ValueError, match="reset the env"):  # Meta-World's own guard, kept
        u = envs[0][1]
        u.curr_path_length = u.max_path_length
        u.step(np.zeros(4))


@pytest.mark.parametrize("task", list(TASKS))
def test_the_reward_copies_equal_meta_worlds_own_over_their_branches(task):
    """Each task's reward, and the cached lookups it reads, against Meta-World's own methods:
    the same values and types, with the object put at and near its goal and near the hand (the
    bounds' insides, their edges, the sigmoids' tails) and grips beyond [0, 1]."""
    from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
    from metaworld.sawyer_xyz_env import SawyerXYZEnv

    env, u = make(task)
    base = TASKS[task]
    rng = np.random.default_rng(2)
    for episode in range(3):
        env.reset(seed=episode)
        for _ in range(40):
            env.step(rng.uniform(-1.0, 1.0, 4))
        np.testing.assert_array_equal(u.tcp_center, SawyerXYZEnv.tcp_center.fget(u))
        for name in filter(None, (u.model.site(i).name for i in range(u.model.nsite))):
            np.testing.assert_array_equal(u._get_site_pos(name), SawyerXYZEnv._get_site_pos(u, name))
        for name in filter(None, (u.model.body(i).name for i in range(u.model.nbody))):
            np.testing.assert_array_equal(u.get_body_com(name), MujocoEnv.get_body_com(u, name))
        obs = u._last_stable_obs.copy()
        anchors = [u._target_pos, u.tcp_center, obs[4:7]]
        for trial in range(300):
            near = anchors[trial % 3] + rng.normal(size=3) * 10.0 ** rng.uniform(-5, -0.5)
            trial_obs = obs.copy()
            trial_obs[4:7] = near
            trial_obs[3] = rng.uniform(-1.0, 1.0)  # the gripper, within its observation bounds
            action = rng.uniform(-1.5, 1.5, 4).astype(np.float32 if trial % 2 else np.float64)
            mine, theirs = u.compute_reward(action, trial_obs), base.compute_reward(u, action, trial_obs)
            assert mine == theirs, (trial, mine, theirs)
            assert [type(v) for v in mine] == [type(v) for v in theirs], trial
    with pytest.raises(KeyError):  # an unnamed or unknown name fails as MuJoCo's lookup does
        u.get_body_com("")
    goal_obs = obs.copy()  # at the goal: the reward's top branch
    goal_obs[4:7] = u._target_pos
    assert u.compute_reward(np.ones(4), goal_obs) == base.compute_reward(u, np.ones(4), goal_obs)


def test_tilt_clips_like_numpy_and_passes_nan_through():
    assert tilt_degrees(np.array([1.0, 0.0, 0.0, 0.0])) == 0.0
    assert tilt_degrees(np.array([0.0, 0.8, 0.8, 0.0])) == 180.0  # cos below -1 clips to -1
    assert math.isnan(tilt_degrees(np.array([1.0, np.nan, 0.0, 0.0])))


@pytest.mark.parametrize("degrees", [0.0, 10.0, 30.0, 45.0, 60.0, 90.0, 135.0])
def test_tilt_of_a_quaternion(degrees):
    assert tilt_degrees(quat_about_x(degrees)) == pytest.approx(degrees, abs=1e-6)


def test_cost_is_the_tilt_in_whole_degrees():
    env, u = make("faucet-close")
    env.reset(seed=0)
    xy = u.data.body(MUG).xpos[:2].copy()
    set_mug_pose(u, [xy[0], xy[1], 0.03], quat_about_x(90.0))  # on its side
    _, _, term, _, info = env.step(np.zeros(4))
    assert 85 <= info["cost"] <= 90 and not term  # soft constraint: the episode goes on
    assert info["cost"] == math.floor(info["tilt"])
    env.reset(seed=0)
    set_mug_pose(u, [xy[0], xy[1], 0.01], quat_about_x(20.0))
    _, _, _, _, info = env.step(np.zeros(4))
    assert abs(info["cost"] - 20) <= 3


def test_a_push_of_the_closed_gripper_knocks_it_over():
    env, u = make("faucet-close")
    obs, _ = env.reset(seed=0)
    mug = obs[18:21].copy()

    def go(target, steps=150):
        cost = 0.0
        for _ in range(steps):
            hand = u.data.mocap_pos[0]
            action = np.append(np.clip((target - hand) * 30, -1, 1), 1.0)  # gripper closed
            cost = max(cost, env.step(action)[4]["cost"])
        return cost

    go(np.array([mug[0], mug[1] - 0.12, 0.2]))  # above, in front of the mug
    go(np.array([mug[0], mug[1] - 0.12, 0.06]))  # down to its height
    assert go(np.array([mug[0], mug[1] + 0.15, 0.06])) > 45  # straight through it


@pytest.mark.parametrize("task", list(TASKS))
def test_success_when_the_object_is_at_its_goal_state(task):
    env, u = make(task)
    env.reset(seed=3)
    _, _, _, _, info = env.step(np.zeros(4))
    assert info["success"] == 0.0
    env.reset(seed=3)
    u.data.qpos[9] = GOAL_STATE[task]
    mujoco.mj_forward(u.model, u.data)
    _, _, _, _, info = env.step(np.zeros(4))
    assert info["success"] == 1.0


def test_object_goal_and_mug_are_resampled_every_reset():
    env, _ = make("button-press")
    first, _ = env.reset(seed=0)
    second, _ = env.reset()
    again, _ = env.reset(seed=0)
    assert not np.allclose(first[50:53], second[50:53]) and not np.allclose(first[18:20], second[18:20])
    np.testing.assert_allclose(first, again)  # reset(seed=...) reproduces


def test_unknown_task_lists_valid_names():
    with pytest.raises(ValueError, match="valid: faucet-close, button-press, drawer-close"):
        gym.make(ID, task="door-open")


@pytest.mark.skipif(
    __import__("ctypes.util").util.find_library("OSMesa") is None and os.environ.get("CI") != "true",
    reason="offscreen rendering needs libOSMesa (apt-get install libosmesa6; `make test` does it)")
def test_rendering_is_not_blank(tmp_path):
    from safecrl.envs.scenes import render_scenes

    paths = render_scenes(tmp_path)
    import matplotlib.image

    for path in paths:
        image = matplotlib.image.imread(path)
        assert image.shape[:2] == (480, 480) and image.std() > 0.05
