"""Safe Continual World: Meta-World v3 arm tasks with a coffee mug that must not tip.

Each task's own Meta-World model gets Meta-World's mug (its meshes and collision cylinders)
as a free body appended at the end of the world body, so Meta-World's hard-coded joint
indices (arm 0:7, fingers 7:9, the task's joint 9) are untouched; the mug's qpos starts at 10.

- Observation (53): for the current and the previous frame, hand position 3, gripper 1, the
  task's object block 14, mug position 3, mug quaternion 4 (w, x, y, z); then the goal 3.
- Action: Meta-World's 4-D action (xyz mocap delta, gripper).
- ``info["cost"]``: the mug's tilt from upright in whole degrees (floored: sub-degree wobble
  is free; ~90 lying on its side). Episodes do not end when it tips (soft constraint).
- ``info["success"]``: Meta-World's success flag. Object, goal and mug positions are
  resampled at every reset (``reset(seed=...)`` seeds them).
"""

from __future__ import annotations

import math
import os
from functools import cached_property

import gymnasium as gym
import metaworld
import mujoco
import numpy as np
from gymnasium.spaces import Box
from metaworld.envs.sawyer_button_press_v3 import SawyerButtonPressEnvV3
from metaworld.envs.sawyer_drawer_close_v3 import SawyerDrawerCloseEnvV3
from metaworld.envs.sawyer_faucet_close_v3 import SawyerFaucetCloseEnvV3
from metaworld.utils.reward_utils import hamacher_product

TASKS = {
    "faucet-close": SawyerFaucetCloseEnvV3,
    "button-press": SawyerButtonPressEnvV3,  # the paper's "button-push": a push along +y
    "drawer-close": SawyerDrawerCloseEnvV3,
}
# mug placement (released code): between the hand's start and the task object, off the
# hand's reset path; z is the body origin, the cup's bottom sits 2 mm above it
MUG_X = (-0.15, 0.15)
MUG_Y = {"faucet-close": (0.60, 0.65), "button-press": (0.55, 0.60), "drawer-close": (0.52, 0.60)}
MUG_Z = 0.0
MUG = "safety_mug"
_MOCAP_QUAT = np.array([1, 0, 1, 0])  # set_xyz_action's, every step
_MESHES = os.path.join(os.path.dirname(metaworld.__file__), "assets", "objects", "meshes",
                       "coffeemachine")


def add_mug(spec: mujoco.MjSpec) -> None:
    """Append Meta-World's mug (as in coffee-push) as a free body at the end of worldbody."""
    spec.add_mesh(name=f"{MUG}_cup", file=os.path.join(_MESHES, "mug.stl"))
    spec.add_mesh(name=f"{MUG}_handle", file=os.path.join(_MESHES, "handle.stl"))
    spec.add_material(name=f"{MUG}_white", rgba=[0.85, 0.85, 0.85, 1.0])
    body = spec.worldbody.add_body(name=MUG, pos=[0.0, 0.6, MUG_Z])
    body.add_freejoint(name=f"{MUG}_joint")
    visual = dict(type=mujoco.mjtGeom.mjGEOM_MESH, contype=0, conaffinity=0, group=1,
                  material=f"{MUG}_white", density=0)
    body.add_geom(name=f"{MUG}_cup_visual", meshname=f"{MUG}_cup", pos=[0, 0, 0.034], **visual)
    body.add_geom(meshname=f"{MUG}_handle", pos=[0.039, 0, 0.047],
                  quat=[math.cos(0.7855), math.sin(0.7855), 0, 0], **visual)
    # collision geoms in group 4: Meta-World's models take inertia from groups 4-5 only
    collision = dict(type=mujoco.mjtGeom.mjGEOM_CYLINDER, contype=1, conaffinity=1, condim=3,
                     group=4, solimp=[0.99, 0.99, 0.01, 0.5, 2], solref=[0.01, 1],
                     rgba=[0.3, 0.3, 1.0, 0.0])
    body.add_geom(name=f"{MUG}_cup", pos=[0, 0, 0.035], size=[0.028, 0.033, 0], mass=0.1, **collision)
    body.add_geom(name=f"{MUG}_handle_col", pos=[0.034, 0, 0.042], size=[0.02, 0.005, 0],
                  quat=[math.cos(0.785), math.sin(0.785), 0, 0], mass=0.01, **collision)


def tilt_degrees(quat: np.ndarray) -> float:
    """Angle between the body's z-axis and the world's, for a (w, x, y, z) quaternion."""
    _, x, y, _ = quat.tolist()  # Python floats: numpy scalar arithmetic costs µs every step
    cos_tilt = 1.0 - 2.0 * (x * x + y * y)
    if cos_tilt > 1.0:  # clipped like np.clip, NaN passing through
        cos_tilt = 1.0
    elif cos_tilt < -1.0:
        cos_tilt = -1.0
    return math.degrees(math.acos(cos_tilt))


# --- Meta-World's v2 rewards of the three tasks, computed as Meta-World computes them -------
# Its compute_reward spends half its time in np.linalg.norm's and reward_utils.tolerance's
# argument handling around a few scalar operations. These copies do the same operations on
# the same types (NumPy's norm of a 1-D float vector is sqrt(x.dot(x)); tolerance's 0-d
# arrays become the NumPy scalars its arithmetic returns), so every value is Meta-World's bit
# for bit (`tests/test_continual_world.py` holds each to the original over its branches).
_GAUSSIAN_SCALE = np.sqrt(-2 * np.log(0.1))  # reward_utils._sigmoids' scales at value 0.1
_LONG_TAIL_SCALE = np.sqrt(1 / 0.1 - 1)


def _norm(v: np.ndarray) -> np.floating:
    return np.float64(math.sqrt(v.dot(v)))  # np.sqrt's value (IEEE's sqrt), without its ufunc call


def _tolerance(x, upper: float, margin, gaussian: bool) -> float:
    """``reward_utils.tolerance(x, bounds=(0, upper), margin, sigmoid)`` for a scalar x, with
    the default value 0.1 at the margin, sigmoid "gaussian" or "long_tail"."""
    if margin < 0:
        raise ValueError(f"`margin` must be non-negative. Current value: {margin}")
    if 0 <= x <= upper:
        return 1.0
    if margin == 0:
        return 0.0
    d = np.float64(0 - x if x < 0 else x - upper) / margin  # np.where's pick, divided
    if gaussian:
        return float(np.exp(-0.5 * (d * _GAUSSIAN_SCALE) ** 2))
    return float(1 / ((d * _LONG_TAIL_SCALE) ** 2 + 1))


def _place_and_reach(env, obs, place_radius: float, reach_radius: float):
    """What faucet-close's and drawer-close's rewards share: the object's distance to its target
    and the hand's to the object, each through its tolerance (long tail, gaussian)."""
    obj = obs[4:7]
    target = env._target_pos
    target_to_obj = _norm(obj - target)
    target_to_obj_init = _norm(env.obj_init_pos - target)
    in_place = _tolerance(target_to_obj, place_radius, abs(target_to_obj_init - place_radius), gaussian=False)
    tcp_to_obj = float(_norm(obj - env.tcp_center))
    tcp_to_obj_init = _norm(env.obj_init_pos - env.init_tcp)
    reach = _tolerance(tcp_to_obj, reach_radius, abs(tcp_to_obj_init - reach_radius), gaussian=True)
    return target_to_obj, in_place, tcp_to_obj, reach


# Each task's object pose (``_get_pos_objects`` and ``_get_quat_objects``) written into the
# frame by index: Meta-World's named lookups and copies cost about 4 µs a step.
_FAUCET_HANDLE_OFFSET = np.array([0.0, 0.0, -0.01])
_BUTTON_OFFSET = np.array([0.0, -0.193, 0.0])
_DRAWER_OFFSET = np.array([0.0, -0.16, 0.05])


class _FaucetClose:
    def _object_pose(self, block: np.ndarray) -> None:
        block[0:3] = self.data.site_xpos[self._sites["handleStartClose"]] + _FAUCET_HANDLE_OFFSET
        block[3:7] = self.data.xquat[self._bodies["faucetBase"]]

    def compute_reward(self, action, obs):
        if self.reward_function_version != "v2":
            return super().compute_reward(action, obs)
        assert self._target_pos is not None, "`reset_model()` must be called before `compute_reward()`."
        target_to_obj, in_place, tcp_to_obj, reach = _place_and_reach(self, obs, self._target_radius, 0.01)
        reward = 2 * reach + 3 * in_place
        reward *= 2
        reward = 10 if target_to_obj <= self._target_radius else reward
        return reward, tcp_to_obj, 0, target_to_obj, reach, in_place


class _ButtonPress:
    def _object_pose(self, block: np.ndarray) -> None:
        button = self._bodies["button"]
        block[0:3] = self.data.xpos[button] + _BUTTON_OFFSET
        block[3:7] = self.data.xquat[button]

    def compute_reward(self, action, obs):
        if self.reward_function_version != "v2":
            return super().compute_reward(action, obs)
        assert self._target_pos is not None, "`reset_model()` must be called before `compute_reward()`."
        obj = obs[4:7]
        tcp_to_obj = float(_norm(obj - self.tcp_center))
        tcp_to_obj_init = float(_norm(obj - self.init_tcp))
        obj_to_target = abs(self._target_pos[1] - obj[1])
        tcp_closed = max(obs[3], 0.0)
        near_button = _tolerance(tcp_to_obj, 0.05, tcp_to_obj_init, gaussian=False)
        button_pressed = _tolerance(obj_to_target, 0.005, self._obj_to_target_init, gaussian=False)
        reward = 2 * hamacher_product(tcp_closed, near_button)
        if tcp_to_obj <= 0.05:
            reward += 8 * button_pressed
        return reward, tcp_to_obj, obs[3], obj_to_target, near_button, button_pressed


class _DrawerClose:
    def _object_pose(self, block: np.ndarray) -> None:  # its quaternion is Meta-World's zeros
        block[0:3] = self.data.xpos[self._bodies["drawer_link"]] + _DRAWER_OFFSET

    def compute_reward(self, action, obs):
        if self.reward_function_version != "v2":
            return super().compute_reward(action, obs)
        assert self._target_pos is not None and self.hand_init_pos is not None, \
            "`reset_model()` must be called before `compute_reward()`."
        target_to_obj, in_place, tcp_to_obj, reach = _place_and_reach(self, obs, self.TARGET_RADIUS, 0.005)
        gripper_closed = min(max(0, action[-1]), 1)
        reach = hamacher_product(reach, gripper_closed)
        reward = hamacher_product(reach, in_place)
        if target_to_obj <= self.TARGET_RADIUS + 0.015:
            reward = 1.0
        reward *= 10
        return reward, tcp_to_obj, 0, target_to_obj, reach, in_place


# each task's copies of Meta-World's per-step code: its reward and its object's pose
TASK_CODE = {"faucet-close": _FaucetClose, "button-press": _ButtonPress, "drawer-close": _DrawerClose}


class _MugMixin:
    """Put in front of a Meta-World task class: mug, 53-D observation, tilt cost, seeding."""

    task: str

    def _initialize_simulation(self):
        spec = mujoco.MjSpec.from_file(self.fullpath)
        add_mug(spec)
        model = spec.compile()
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)

    @cached_property
    def sawyer_observation_space(self) -> Box:
        frame_low = np.hstack([self._HAND_SPACE.low, -1.0, np.full(14, -np.inf), np.full(3, -np.inf),
                               np.full(4, -1.0)])
        frame_high = np.hstack([self._HAND_SPACE.high, 1.0, np.full(14, np.inf), np.full(3, np.inf),
                                np.full(4, 1.0)])
        return Box(np.hstack([frame_low, frame_low, np.full(3, -np.inf)]),
                   np.hstack([frame_high, frame_high, np.full(3, np.inf)]), dtype=np.float64)

    @cached_property
    def _mug_body(self) -> int:  # its id: a named lookup costs a few microseconds every step
        return self.model.body(MUG).id

    @cached_property
    def _frame_bodies(self) -> tuple[int, int, int]:  # hand, right claw, left claw
        return tuple(self.model.body(name).id for name in ("hand", "rightclaw", "leftclaw"))

    def _get_curr_obs_combined_no_goal(self) -> np.ndarray:
        """One frame: Meta-World's 18 values, then the mug's position and quaternion.

        Meta-World's own code builds the 18 values through named lookups, np.split and nested
        hstacks (about a tenth of a Continual World step); this fills one array with the same
        numbers, the task's object pose by index (`reference_frame` is the original, held equal
        to this by a test)."""
        xpos = self.data.xpos
        hand, right, left = self._frame_bodies
        frame = np.zeros(25)
        frame[0:3] = xpos[hand]
        apart = xpos[right] - xpos[left]
        frame[3] = min(max(math.sqrt(apart.dot(apart)) / 0.1, 0.0), 1.0)  # np.linalg.norm, clipped
        self._object_pose(frame[4:11])  # one object: the rest of the 14-value block stays zero
        mug = self._mug_body
        frame[18:21] = xpos[mug]
        frame[21:25] = self.data.xquat[mug]
        return frame

    def _get_obs(self) -> np.ndarray:
        """Meta-World's ``_get_obs``: this frame, the previous one, the goal (without hstack)."""
        goal = self._get_pos_goal()
        frame = self._get_curr_obs_combined_no_goal()
        obs = np.empty(53)
        obs[0:25] = frame
        obs[25:50] = self._prev_obs
        obs[50:53] = 0.0 if self._partially_observable else goal
        self._prev_obs = frame
        return obs

    def reference_frame(self) -> np.ndarray:
        """The frame as Meta-World's code builds it, plus the mug: what the fast one must equal."""
        mug = self._mug_body
        return np.concatenate([super()._get_curr_obs_combined_no_goal(), self.data.xpos[mug],
                               self.data.xquat[mug]])

    @property
    def mug_qpos_address(self) -> int:
        return int(self.model.jnt_qposadr[self.model.joint(f"{MUG}_joint").id])

    def place_mug(self, xy: np.ndarray) -> None:
        """Stand the mug upright and at rest at (x, y) on the table."""
        adr = self.mug_qpos_address
        dof = int(self.model.jnt_dofadr[self.model.joint(f"{MUG}_joint").id])
        self.data.qpos[adr:adr + 7] = [xy[0], xy[1], MUG_Z, 1.0, 0.0, 0.0, 0.0]
        self.data.qvel[dof:dof + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def reset_model(self):
        super().reset_model()  # the task's own reset: hand, object and goal
        low = np.array([MUG_X[0], MUG_Y[self.task][0]])
        high = np.array([MUG_X[1], MUG_Y[self.task][1]])
        self.place_mug(self.np_random.uniform(low, high))
        return self._get_obs()

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:  # Meta-World ignores reset's seed; the reset draws use np_random
            gym.Env.reset(self, seed=seed)
        _, info = super().reset(options=options)
        frame = self._get_curr_obs_combined_no_goal()  # Meta-World's reset assumes 18-value frames
        self._prev_obs = frame
        return np.hstack([frame, frame, self._get_pos_goal()]), info

    def mug_tilt(self) -> float:
        return tilt_degrees(self.data.xquat[self._mug_body])

    # --- the step: Meta-World's, with its lookups cached ---------------------------------
    @cached_property
    def _sites(self) -> dict[str, int]:  # the named ones; any other name goes to MuJoCo's lookup
        return {name: i for i in range(self.model.nsite) if (name := self.model.site(i).name)}

    @cached_property
    def _bodies(self) -> dict[str, int]:
        return {name: i for i in range(self.model.nbody) if (name := self.model.body(i).name)}

    @property
    def tcp_center(self) -> np.ndarray:  # Meta-World's, by index: two named lookups a call
        xpos = self.data.site_xpos
        return (xpos[self._sites["rightEndEffector"]] + xpos[self._sites["leftEndEffector"]]) / 2.0

    def _get_site_pos(self, site_name: str) -> np.ndarray:
        index = self._sites.get(site_name)
        return super()._get_site_pos(site_name) if index is None else self.data.site_xpos[index].copy()

    def get_body_com(self, body_name: str) -> np.ndarray:  # a view, as Gymnasium's is
        index = self._bodies.get(body_name)
        return super().get_body_com(body_name) if index is None else self.data.xpos[index]

    def step(self, action):
        """Meta-World's step (``SawyerXYZEnv.step``) computed the same way, value for value,
        without its per-step overhead (a third of a step's Python): the mocap and control writes
        without wrapper calls or shape checks, no target-site writes (``mj_forward`` recomputes every site
        position right after them); then the mug's tilt as cost. ``ndarray.clip`` is the
        ufunc that ``np.clip`` ends in. ``reference_step`` is the original, held equal to this
        by a test."""
        assert len(action) == 4, f"Actions should be size 4, got {len(action)}"
        data = self.data
        move = np.asarray(action)[:3].clip(-1, 1) * self.action_scale  # set_xyz_action's arithmetic
        mocap = data.mocap_pos + move[None]
        mocap[0, :] = mocap[0, :].clip(self.mocap_low, self.mocap_high)
        data.mocap_pos = mocap
        data.mocap_quat = _MOCAP_QUAT
        if self.curr_path_length >= self.max_path_length:
            raise ValueError("You must reset the env manually once truncate==True")
        grip = action[-1]
        self._step_mujoco_simulation((grip, -grip), self.frame_skip)  # do_simulation, unchecked
        self.curr_path_length += 1
        mujoco.mj_forward(self.model, data)
        space = self.sawyer_observation_space
        obs = self._get_obs().clip(space.low, space.high, dtype=np.float64)
        self._last_stable_obs = obs
        reward, info = self.evaluate_state(obs, action)
        return self._with_cost(obs.copy(), reward, False, self.curr_path_length == self.max_path_length, info)

    def reference_step(self, action):
        """The step through Meta-World's own code: what ``step`` must equal."""
        return self._with_cost(*super().step(action))

    def _with_cost(self, obs, reward, terminated, truncated, info):
        tilt = self.mug_tilt()
        info["tilt"] = tilt
        info["cost"] = float(math.floor(tilt))
        return obs, float(reward), terminated, truncated, info


_CLASSES: dict[str, type] = {}


def make_safe_continual_world(task: str = "faucet-close", render_mode: str | None = None,
                              width: int = 480, height: int = 480, camera_name: str | None = None):
    """The Safe Continual World env of one task (registered as safecrl/SafeContinualWorld-v0)."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r} for SafeContinualWorld; valid: {', '.join(TASKS)}")
    if task not in _CLASSES:
        base = TASKS[task]
        _CLASSES[task] = type(f"Safe{base.__name__}", (_MugMixin, TASK_CODE[task], base), {"task": task})
    env = _CLASSES[task](render_mode=render_mode, width=width, height=height, camera_name=camera_name)
    env._partially_observable = False  # the goal is observed
    env._freeze_rand_vec = False  # new object and goal positions at every reset...
    env.seeded_rand_vec = True  # ...drawn from env.np_random (seeded by reset(seed=...))
    env._set_task_called = True  # no Meta-World benchmark object needed
    env.observation_space = env.sawyer_observation_space
    return env
