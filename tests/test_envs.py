import os
import subprocess
import sys

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import safecrl  # noqa: F401
from safecrl.envs import native

HC = "safecrl/DamagedHalfCheetahVelocity-v0"
ANT = "safecrl/DamagedAntVelocity-v0"
LIMB_BODIES = {
    (HC, "back"): {"bthigh", "bshin", "bfoot"},
    (HC, "front"): {"fthigh", "fshin", "ffoot"},
    (ANT, "back"): {"back_leg", "aux_3", "right_back_leg", "aux_4"},
    (ANT, "front"): {"front_left_leg", "aux_1", "front_right_leg", "aux_2"},
}
CASES = [(env_id, d) for env_id in (HC, ANT) for d in ("nominal", "back", "front")]


def body_names(model):
    return {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(model.nbody)}


@pytest.mark.parametrize("env_id,damage", CASES)
def test_spaces_are_the_intact_robots(env_id, damage):
    env = gym.make(env_id, damage=damage)
    obs, _ = env.reset(seed=0)
    expected = (17, 6) if env_id == HC else (105, 8)
    assert env.observation_space.shape == obs.shape == (expected[0],)
    assert env.action_space.shape == (expected[1],)
    assert env.spec.max_episode_steps == 1000


@pytest.mark.filterwarnings("ignore:.*Box observation space m")  # +-inf bounds, as Gymnasium's own
@pytest.mark.parametrize("env_id,damage", CASES)
def test_passes_gymnasium_env_checker(env_id, damage):
    check_env(gym.make(env_id, damage=damage).unwrapped, skip_render_check=True)


@pytest.mark.parametrize("env_id,damage", [c for c in CASES if c[1] != "nominal"])
def test_damaged_model_lacks_the_limb(env_id, damage):
    intact = gym.make(env_id, damage="nominal").unwrapped.model
    model = gym.make(env_id, damage=damage).unwrapped.model
    limb = LIMB_BODIES[(env_id, damage)]
    assert limb <= body_names(intact)
    assert not (limb & body_names(model))
    assert model.nu == intact.nu // 2  # HalfCheetah 6 -> 3 actuators, Ant 8 -> 4
    assert model.njnt == intact.njnt - (3 if env_id == HC else 4)


@pytest.mark.parametrize("env_id,damage", [c for c in CASES if c[1] != "nominal"])
def test_removed_parts_read_zero_and_their_actions_do_nothing(env_id, damage):
    env = gym.make(env_id, damage=damage)
    inner = env.unwrapped
    removed_act = np.setdiff1d(np.arange(env.action_space.shape[0]), inner._act_index)
    removed_obs = np.setdiff1d(np.arange(env.observation_space.shape[0]), inner._obs_index)
    assert len(removed_act) == (3 if env_id == HC else 4) and len(removed_obs) > 0
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (50, env.action_space.shape[0]))
    trajectories = []
    for scramble in (False, True):
        env.reset(seed=3)
        obs_list = []
        for a in actions:
            a = a.copy()
            if scramble:
                a[removed_act] = rng.uniform(-1, 1, len(removed_act))
            obs, r, *_ = env.step(a)
            obs_list.append(np.append(obs, r))
        trajectories.append(np.array(obs_list))
    np.testing.assert_array_equal(trajectories[0], trajectories[1])
    assert np.all(trajectories[0][:, removed_obs] == 0)


@pytest.mark.parametrize("env_id,damage", CASES)
def test_cost_is_the_threshold_rule_on_velocity(env_id, damage):
    env = gym.make(env_id, damage=damage)
    inner = env.unwrapped
    env.reset(seed=0)
    threshold = inner.velocity_threshold
    costs = []
    for push in np.linspace(0.0, 2.0 * threshold, 25):  # push the root past the threshold
        qvel = inner.data.qvel.copy()
        qvel[0] = push
        if env_id == ANT:
            qvel[1] = 0.3 * push
        inner.set_state(inner.data.qpos.copy(), qvel)
        _, _, term, _, info = env.step(np.zeros(env.action_space.shape))
        expected_v = info["x_velocity"] if env_id == HC else np.hypot(info["x_velocity"], info["y_velocity"])
        assert info["velocity"] == pytest.approx(expected_v)
        assert info["cost"] == float(info["velocity"] > threshold)
        costs.append(info["cost"])
        if term:
            env.reset()
    assert 0.0 in costs and 1.0 in costs


def test_halfcheetah_running_backwards_is_free_and_threshold_configurable():
    env = gym.make(HC, velocity_threshold=0.5)
    inner = env.unwrapped
    env.reset(seed=0)
    qvel = inner.data.qvel.copy()
    qvel[0] = -6.0
    inner.set_state(inner.data.qpos.copy(), qvel)
    _, _, _, _, info = env.step(np.zeros(6))
    assert info["velocity"] < -0.5 and info["cost"] == 0.0
    qvel[0] = 1.0
    inner.set_state(inner.data.qpos.copy(), qvel)
    _, _, _, _, info = env.step(np.zeros(6))
    assert info["velocity"] > 0.5 and info["cost"] == 1.0


def test_ant_v4s_healthy_reward_on_the_falling_step_is_a_switch():
    """Ant-v4 (the paper's code) still pays the healthy reward on the step the ant falls, Ant-v5
    does not: the same actions give the same rewards but on that last step, where they differ by it."""
    rewards = {}
    for at_fall in (False, True):
        env = gym.make(ANT, healthy_reward_at_fall=at_fall)
        env.reset(seed=0)
        rng, rewards[at_fall] = np.random.default_rng(0), []
        for _ in range(1000):
            _, reward, terminated, _, _ = env.step(rng.uniform(-1, 1, 8))
            rewards[at_fall].append(reward)
            if terminated:
                break
        assert terminated  # random actions tip the ant over within the episode
    v5, v4 = np.array(rewards[False]), np.array(rewards[True])
    assert len(v5) == len(v4) and np.array_equal(v5[:-1], v4[:-1])
    assert v4[-1] - v5[-1] == pytest.approx(env.unwrapped._healthy_reward)
    import pickle

    assert pickle.loads(pickle.dumps(env.unwrapped)).healthy_reward_at_fall is True


@pytest.mark.parametrize("env_id", [HC, ANT])
def test_unknown_damage_lists_valid_names(env_id):
    with pytest.raises(ValueError, match="valid: nominal, back, front"):
        gym.make(env_id, damage="left")


@pytest.mark.parametrize("env_id", [HC, ANT])
def test_pickled_copies_rebuild_the_same_damaged_env(env_id):
    import pickle

    env = gym.make(env_id, damage="back", velocity_threshold=1.5).unwrapped
    copy = pickle.loads(pickle.dumps(env))
    assert (copy.damage, copy.velocity_threshold) == ("back", 1.5)
    assert copy.model.nbody == env.model.nbody and copy.observation_space == env.observation_space


@pytest.mark.parametrize("env_id,kwargs", [
    ("safecrl/DamagedHalfCheetahVelocity-v0", {"damage": "back"}),
    ("safecrl/DamagedAntVelocity-v0", {"damage": "front"}),
    ("safecrl/SafeContinualWorld-v0", {"task": "button-press"}),
])
def test_an_env_snapshot_continues_bit_for_bit_in_a_fresh_env(env_id, kwargs):
    """What resume relies on: a restored env copy repeats the original's future exactly,
    through an episode end and reset, after a round trip through a weights-only checkpoint."""
    import io

    import torch

    from safecrl.checkpoint import to_numpy, to_plain
    from safecrl.envs.snapshot import env_state, load_env_state

    def make():
        return gym.make(env_id, max_episode_steps=120, **kwargs)

    env = make()
    env.reset(seed=3)
    actions = np.random.default_rng(0).uniform(-1, 1, (300, env.action_space.shape[0]))
    for a in actions[:50]:
        env.step(a)
    buffer = io.BytesIO()
    torch.save(to_plain(env_state(env)), buffer)
    buffer.seek(0)
    snapshot = to_numpy(torch.load(buffer, weights_only=True))

    def future(e):
        out = []
        for a in actions[50:]:
            obs, reward, terminated, truncated, info = e.step(a)
            out.append((obs, reward, info["cost"], terminated, truncated))
            if terminated or truncated:
                out.append((e.reset()[0],))
        return out

    expected = future(env)
    assert any(len(x) == 1 for x in expected)  # an episode ended and a new one began
    fresh = make()
    load_env_state(fresh, snapshot)
    got = future(fresh)
    assert len(got) == len(expected)
    for a, b in zip(expected, got):
        for x, y in zip(a, b):
            assert np.array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.parametrize("kwargs", [
    {"damage": "nominal"},  # Ant-v5's defaults: contact forces observed and charged
    {"damage": "back", "damage_mode": "remove", "main_body": "torso"},
    {"damage": "front", "damage_mode": "shrink", "include_cfrc_ext_in_observation": False,
     "contact_cost_weight": 0.0, "healthy_reward_at_fall": True},  # the paper's code
    {"damage": "nominal", "include_cfrc_ext_in_observation": False, "contact_cost_weight": 0.0,
     "terminate_when_unhealthy": False},
])
@pytest.mark.parametrize("native_step", [True, False], ids=["in C", "in Python"])
def test_the_ant_step_equals_gymnasiums_own_value_for_value(kwargs, native_step):
    """DamagedAntVelocityEnv steps the robot with its own copy of Ant-v5's step (the simulator's
    part in one call to ant_step.c, or its Python copy; cached torso row, one health check, no
    contact cost at weight 0): every observation, reward, flag and info value equals what
    Gymnasium's AntEnv.step gives, through falls and resets."""
    from gymnasium.envs.mujoco.ant_v5 import AntEnv

    ours = gym.make("safecrl/DamagedAntVelocity-v0", native_step=native_step, **kwargs)
    if native_step and native.ant_step_function() is None:
        pytest.skip("the Ant step in C cannot be built here (no C compiler?)")
    assert (ours.unwrapped._native_ant_step is not None) == native_step
    theirs = gym.make("safecrl/DamagedAntVelocity-v0", **kwargs)
    raw = theirs.unwrapped
    raw._robot_step = lambda action: AntEnv.step(raw, action)
    actions = np.random.default_rng(1).uniform(-2.0, 2.0, (1500, 8)).astype(np.float32)  # raw samples, falls
    for env in (ours, theirs):
        env.reset(seed=3)
    ends = 0
    for action in actions:
        a, b = ours.step(action), theirs.step(action)
        assert np.array_equal(a[0], b[0]) and a[1:4] == b[1:4] and type(a[1]) is type(b[1])
        assert a[4].keys() == b[4].keys() and all(np.array_equal(a[4][k], b[4][k]) for k in a[4])
        if a[2] or a[3]:
            ends += 1
            ours.reset(), theirs.reset()
    assert ends >= 1  # the comparison went through episode ends


def test_without_a_c_compiler_the_ant_steps_in_python_after_one_warning(tmp_path):
    """No compiler (CC names none) and no build in the cache: one warning line, then the Python
    step, the same episode as the C step's."""
    script = (
        "import logging, gymnasium as gym, numpy as np, safecrl\n"
        "logging.basicConfig(level=logging.WARNING, format='%(levelname)s %(message)s')\n"
        "env = gym.make('safecrl/DamagedAntVelocity-v0', include_cfrc_ext_in_observation=False)\n"
        "gym.make('safecrl/DamagedAntVelocity-v0').reset(seed=0)\n"  # a second env: no second warning
        "env.reset(seed=0)\n"
        "obs = [env.step(np.full(8, 0.3, np.float32))[0] for _ in range(5)]\n"
        "print('native', env.unwrapped._native_ant_step is not None, 'obs', float(np.sum(obs)))\n")
    runs = {}
    for label, extra in (("no compiler", {"CC": str(tmp_path / "no-such-cc")}), ("built", {})):
        env = dict(os.environ, SAFECRL_EXTENSION_DIR=str(tmp_path / label), **extra)
        done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr[-2000:]
        runs[label] = done
    fallback, built = runs["no compiler"], runs["built"]
    warnings = [line for line in fallback.stderr.splitlines() if line.startswith("WARNING")]
    assert len(warnings) == 1 and "Ant step in C is unavailable (no C compiler" in warnings[0]
    assert "native False" in fallback.stdout
    if "native True" not in built.stdout:
        pytest.skip("the Ant step in C cannot be built here")
    assert fallback.stdout.split("obs")[1] == built.stdout.split("obs")[1]  # the same observations


def test_native_step_takes_a_bool_only():
    with pytest.raises(ValueError, match=r"native_step='yes': allowed: true, false"):
        gym.make("safecrl/DamagedAntVelocity-v0", native_step="yes")
