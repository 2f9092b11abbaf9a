"""Plain Gymnasium environments, registered under the ``safecrl/`` namespace on import."""

import gymnasium

ENV_IDS = {
    "safecrl/DamagedHalfCheetahVelocity-v0": "safecrl.envs.damaged_mujoco:DamagedHalfCheetahVelocityEnv",
    "safecrl/DamagedAntVelocity-v0": "safecrl.envs.damaged_mujoco:DamagedAntVelocityEnv",
    "safecrl/SafeContinualWorld-v0": "safecrl.envs.safe_continual_world:make_safe_continual_world",
}
EPISODE_STEPS = {"safecrl/SafeContinualWorld-v0": 500}  # Meta-World's max_path_length


def register_envs() -> None:
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point=entry_point,
                               max_episode_steps=EPISODE_STEPS.get(env_id, 1000))


register_envs()
