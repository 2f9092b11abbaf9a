"""Plain Gymnasium environments, registered under the ``safecrl/`` namespace on import."""

import gymnasium

ENV_IDS = {
    "safecrl/DamagedHalfCheetahVelocity-v0": "safecrl.envs.damaged_mujoco:DamagedHalfCheetahVelocityEnv",
    "safecrl/DamagedAntVelocity-v0": "safecrl.envs.damaged_mujoco:DamagedAntVelocityEnv",
}


def register_envs() -> None:
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point=entry_point, max_episode_steps=1000)


register_envs()
