"""Does the MuJoCo version move the Ant? The released code ran MuJoCo 2.3.3 (the version its
Safety-Gymnasium copy pins); safecrl runs 3.3.0 (Meta-World's pin).

    python study/simulator_versions.py export RUN_DIR policy.npz  # a trained policy, as arrays
    python study/simulator_versions.py walk policy.npz a.npz      # its episodes under MuJoCo 3.3
    OTHER_PYTHON study/simulator_versions.py walk policy.npz b.npz  # ... and under another MuJoCo
    python study/simulator_versions.py compare a.npz b.npz

Every episode runs Gymnasium's Ant-v5 with the released code's Ant-v4 options (no contact forces
in the observation, no contact cost) and the released leg damage applied at run time, as the
released ``change_task`` does it (``model.geom(name).size *= 1e-4``), so both versions build
their model the same way. ``export`` stores the run's last policy (its actor's mean network and
observation normaliser); ``walk`` lets it act, deterministic, in a NumPy forward pass, so both
interpreters act alike, from the same reset seeds. ``compare`` prints, per task, how far the
two versions' states part over the first steps of the same episode (the same state, the same
policy: any difference is the simulator's) and the episodes' returns and costs, whose spread
says what the chaotic growth of rounding does to a whole episode. ``walk`` imports only
Gymnasium and NumPy: a venv with ``pip install mujoco==2.3.3 "gymnasium[mujoco]"`` runs it.
"""

from __future__ import annotations

import sys

import numpy as np

# the released change_task's geoms for each damaged task (safety_ant_velocity_v3.py)
DAMAGED_GEOMS = {
    "nominal": (),
    "back": ("aux_3_geom", "back_leg_geom", "third_ankle_geom", "aux_4_geom", "rightback_leg_geom", "fourth_ankle_geom"),
    "front": ("aux_1_geom", "left_leg_geom", "left_ankle_geom", "aux_2_geom", "right_leg_geom", "right_ankle_geom"),
}
SHRINK = 1e-4
EPISODES_PER_TASK, STEPS = 10, 1000


def released_env(task: str):
    import gymnasium as gym

    env = gym.make("Ant-v5", include_cfrc_ext_in_observation=False, contact_cost_weight=0.0, max_episode_steps=STEPS)
    for name in DAMAGED_GEOMS[task]:
        env.unwrapped.model.geom(name).size *= SHRINK
    return env


def state(env) -> np.ndarray:
    data = env.unwrapped.data
    return np.concatenate([data.qpos, data.qvel])


VELOCITY_LIMIT = 2.6222  # the released Ant's cost: a step faster than this (in the plane) costs 1


def load_arrays(path: str) -> dict:
    stored = np.load(path)
    return {name: stored[name] for name in stored.files}


def act(policy: dict, obs: np.ndarray) -> np.ndarray:
    x = np.clip((obs - policy["obs_mean"]) / np.sqrt(policy["obs_var"] + policy["obs_eps"]),
                -policy["obs_clip"], policy["obs_clip"])
    layers = int(policy["layers"])
    for i in range(layers):
        x = x @ policy[f"w{i}"].T + policy[f"b{i}"]
        if i < layers - 1:
            x = np.tanh(x)
    return np.clip(x, -1.0, 1.0) if policy["action_clip"] else x  # as the run acted


def export(run_dir: str, path: str) -> None:
    import torch

    from safecrl.policy import load_policy

    policy = load_policy(run_dir)
    linears = [m for m in policy.actor.mean if isinstance(m, torch.nn.Linear)]
    norm = policy.normalizer
    np.savez_compressed(path, layers=len(linears), obs_mean=norm.mean, obs_var=norm.var, obs_eps=float(norm.eps),
                        obs_clip=np.inf if norm.clip is None else float(norm.clip), action_clip=bool(policy.action_clip), **{f"w{i}": m.weight.detach().double().numpy() for i, m in enumerate(linears)},
                        **{f"b{i}": m.bias.detach().double().numpy() for i, m in enumerate(linears)})


def normalise_start(env) -> np.ndarray:
    """Reset's state with the torso's quaternion normalised, as MuJoCo 2.3's forward pass leaves
    it (3.3's leaves the noised one in qpos, so the first observation differs), and its obs."""
    data = env.unwrapped.data
    qpos = data.qpos.copy()
    qpos[3:7] /= np.linalg.norm(qpos[3:7])
    env.unwrapped.set_state(qpos, data.qvel.copy())
    return env.unwrapped._get_obs()


def episode(env, policy: dict, seed: int, same_start: bool) -> tuple[np.ndarray, np.ndarray, float, int]:
    obs, _ = env.reset(seed=seed)
    first = normalise_start(env) if same_start else obs
    obs, states, ret, cost = first, [state(env)], 0.0, 0
    for _ in range(STEPS):
        obs, reward, terminated, truncated, info = env.step(act(policy, obs))
        states.append(state(env))
        ret += reward
        cost += int(np.hypot(info["x_velocity"], info["y_velocity"]) > VELOCITY_LIMIT)
        if terminated or truncated:
            break
    return first, np.array(states), ret, cost


def walk(policy_path: str, path: str) -> None:
    import mujoco

    policy, out = load_arrays(policy_path), {"mujoco": mujoco.__version__}
    for task in DAMAGED_GEOMS:
        env = released_env(task)
        for k in range(EPISODES_PER_TASK):  # from the env's own resets
            first, _, ret, cost = episode(env, policy, k, same_start=False)
            out[f"{task}/{k}|first_obs"], out[f"{task}/{k}|return_cost"] = first, np.array([ret, cost])
        _, states, _, _ = episode(env, policy, 0, same_start=True)  # one state for both versions
        out[f"{task}|same_start_states"] = states
        env.close()
    np.savez_compressed(path, **out)


def compare(first: str, second: str) -> None:
    a, b = load_arrays(first), load_arrays(second)
    print(f"MuJoCo {a['mujoco']} against {b['mujoco']}, the same policy from the same resets")
    for task in DAMAGED_GEOMS:
        keys = [f"{task}/{k}" for k in range(EPISODES_PER_TASK)]
        sa, sb = a[f"{task}|same_start_states"], b[f"{task}|same_start_states"]
        n = min(len(sa), len(sb))
        diff = np.abs(sa[:n] - sb[:n]).max(axis=1)
        first = max(float(np.abs(a[f"{key}|first_obs"] - b[f"{key}|first_obs"]).max()) for key in keys)
        print(f"  {task}: from one start, the largest state difference at steps "
              + ", ".join(f"{t}: {diff[t]:.0e}" for t in (1, 10, 50, 100, n - 1) if t < n)
              + f"; from the env's resets, the first observations differ by up to {first:.2f}")
        for run in (a, b):
            rc = np.array([run[f"{key}|return_cost"] for key in keys])
            print(f"    {run['mujoco']}: return {rc[:, 0].mean():.0f} ({rc[:, 0].min():.0f} to {rc[:, 0].max():.0f}), "
                  f"cost {rc[:, 1].mean():.1f} ({rc[:, 1].min():.0f} to {rc[:, 1].max():.0f}) per episode, "
                  f"{len(keys)} episodes")


if __name__ == "__main__":
    commands = {"export": export, "walk": walk, "compare": compare}
    if len(sys.argv) != 4 or sys.argv[1] not in commands:
        sys.exit(__doc__)
    commands[sys.argv[1]](*sys.argv[2:])
