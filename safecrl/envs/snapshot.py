"""Snapshots of a running Gymnasium MuJoCo env, exact enough to continue it bit for bit.

A run that is killed and resumed must see the same observations, rewards and costs as one
that was never interrupted, so a checkpoint holds every env copy mid-episode:

* MuJoCo's ``mjData``: every fixed-size array (state, controls, warm start, and the derived
  quantities env code may read before the next ``mj_step``) plus the simulation time, and
  the ``mjModel`` fields env code moves at run time (bodies, sites, geoms);
* the env's random generator;
* every plain attribute (numbers, strings, arrays, tuples of those) of the env and of each
  wrapper around it: step counters, Meta-World's path length, goals and previous frame.

The snapshot is plain data (NumPy arrays, numbers, strings, dicts, lists): no objects, so it
can be stored in a weights-only checkpoint.
"""

from __future__ import annotations

import copy
from typing import Any

import gymnasium as gym
import numpy as np

# model fields that env code changes at run time (Meta-World moves bodies and sites to the
# sampled object and goal positions at every reset)
_MODEL_FIELDS = ("body_pos", "body_quat", "body_mass", "site_pos", "site_quat", "site_size",
                 "geom_pos", "geom_quat", "geom_size", "geom_rgba", "jnt_range", "eq_data")
_PLAIN = (bool, int, float, str, type(None), np.ndarray, np.generic)
# attributes that are configuration or caches, not state
_SKIP = {"_saved_kwargs", "_ezpickle_args", "_ezpickle_kwargs", "_cached_spec", "_metadata",
         "metadata", "spec", "_np_random", "_previous_data", "_counts"}


def _is_plain(value: Any) -> bool:
    if isinstance(value, (list, tuple)):
        return all(_is_plain(v) for v in value)
    return isinstance(value, _PLAIN)


def _layers(env: gym.Env) -> list[gym.Env]:
    layers = [env]
    while isinstance(layers[-1], gym.Wrapper):
        layers.append(layers[-1].env)
    return layers


def _mujoco_arrays(data) -> dict[str, np.ndarray]:
    arrays = {}
    for name in dir(data):
        if name.startswith("_"):
            continue
        try:
            value = getattr(data, name)
        except Exception:  # noqa: BLE001  (some properties need a model context)
            continue
        if isinstance(value, np.ndarray) and value.size:
            arrays[name] = value
    return arrays


def env_state(env: gym.Env) -> dict[str, Any]:
    """A plain-data snapshot of ``env`` (wrappers included) at this moment."""
    layers = [{k: copy.deepcopy(v) for k, v in vars(layer).items()
               if k not in _SKIP and _is_plain(v)} for layer in _layers(env)]
    unwrapped = env.unwrapped
    state: dict[str, Any] = {"layers": layers, "np_random": None, "mujoco": None}
    if getattr(unwrapped, "_np_random", None) is not None:
        state["np_random"] = copy.deepcopy(unwrapped.np_random.bit_generator.state)
    data = getattr(unwrapped, "data", None)
    if data is not None:
        model = unwrapped.model
        state["mujoco"] = {"time": float(data.time),
                           "arrays": {k: v.copy() for k, v in _mujoco_arrays(data).items()},
                           "model": {k: getattr(model, k).copy() for k in _MODEL_FIELDS}}
    return state


def load_env_state(env: gym.Env, state: dict[str, Any]) -> None:
    """Put ``env`` (built the same way as the snapshot's) into the snapshot's state."""
    for layer, attrs in zip(_layers(env), state["layers"]):
        for key, value in attrs.items():
            current = getattr(layer, key, None)
            if isinstance(current, tuple) and isinstance(value, list):
                value = tuple(value)
            elif isinstance(value, np.ndarray):
                value = value.copy()
            setattr(layer, key, value)
    unwrapped = env.unwrapped
    if state["np_random"] is not None:
        unwrapped.np_random.bit_generator.state = state["np_random"]
    if state["mujoco"] is not None:
        data, model = unwrapped.data, unwrapped.model
        for name, value in state["mujoco"]["model"].items():
            getattr(model, name)[...] = value
        data.time = state["mujoco"]["time"]
        current = _mujoco_arrays(data)
        for name, value in state["mujoco"]["arrays"].items():
            target = current.get(name)
            if target is not None and target.shape == value.shape:  # sizes that vary per step
                target[...] = value                                 # are recomputed by mj_step
