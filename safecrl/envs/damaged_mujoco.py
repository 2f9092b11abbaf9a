"""Damaged HalfCheetah / Ant velocity environments.

The paper's damage removes a limb from the MuJoCo model. We load Gymnasium's own XML
with ``mujoco.MjSpec``, delete the limb's actuators and detach its subtree, and compile
that model in place of the original. Everything else (reward, termination, reset noise)
is Gymnasium's ``HalfCheetah-v5`` / ``Ant-v5`` code.

Observation and action sizes stay those of the intact robot so one network serves every
task: observation entries that belong to removed joints/bodies are 0, and action entries
of removed joints are ignored (they neither move anything nor enter the control cost).

``damage_mode="shrink"`` is the paper's released code instead: the limb stays in the model,
its joints kept and actuated, but its geoms shrink by 1e-4 (HalfCheetah: its bodies are also
moved onto their parents' origins and their masses scaled by 1e-4; Ant: geoms only).

Gymnasium's own keyword arguments are honoured: the observation layout follows
``exclude_current_positions_from_observation`` and (Ant) ``include_cfrc_ext_in_observation``.
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np
from gymnasium.envs.mujoco.ant_v5 import AntEnv
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv
from gymnasium.spaces import Box
from gymnasium.utils import EzPickle

from safecrl.envs import native
from safecrl.finite import all_finite

DAMAGE_MODES = ("remove", "shrink")
SHRINK_SCALE = 1e-4  # the paper's code: the damaged limb's geoms (and masses) times 1e-4
_JOINT_QPOS_SIZE = {mujoco.mjtJoint.mjJNT_FREE: 7, mujoco.mjtJoint.mjJNT_BALL: 4}
_JOINT_DOF_SIZE = {mujoco.mjtJoint.mjJNT_FREE: 6, mujoco.mjtJoint.mjJNT_BALL: 3}


def _name_anonymous_bodies(spec: mujoco.MjSpec) -> None:
    """Give every unnamed body a stable name so bodies can be matched across models."""
    for body in spec.bodies:
        if body.name == "" and body.parent is not None:
            siblings = [b for b in body.parent.bodies]
            body.name = f"{body.parent.name}/child{siblings.index(body)}"


def _limb_joints(body: mujoco.MjsBody) -> set[str]:
    names = {j.name for j in body.joints}
    for child in body.bodies:
        names |= _limb_joints(child)
    return names


def build_model(xml_path: str, removed_limbs: tuple[str, ...]) -> mujoco.MjModel:
    """Compile ``xml_path`` with the bodies in ``removed_limbs`` (and their subtrees) removed."""
    spec = mujoco.MjSpec.from_file(xml_path)
    _name_anonymous_bodies(spec)
    for limb in removed_limbs:
        body = spec.body(limb)
        if body is None:
            raise ValueError(f"xml_file {xml_path}: no body {limb!r}, the limb this damage removes")
        joints = _limb_joints(body)
        for actuator in list(spec.actuators):
            if actuator.target in joints:
                actuator.delete()
        spec.detach_body(body)
    return spec.compile()


def shrink_limbs(model: mujoco.MjModel, limbs: tuple[str, ...], move_bodies: bool,
                 scale_masses: bool) -> None:
    """The paper's code's damage, in place: every geom of each limb's subtree shrunk by
    SHRINK_SCALE; optionally its bodies moved onto their parents' origins and their masses
    scaled (inertias are left as compiled, as the paper's code left them)."""
    for limb in limbs:
        root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, limb)
        if root < 0:
            raise ValueError(f"the model has no body {limb!r}, the limb this damage shrinks")
        subtree = [b for b in range(model.nbody) if _descends_from(model, b, root)]
        model.geom_size[np.isin(model.geom_bodyid, subtree)] *= SHRINK_SCALE
        if move_bodies:
            model.body_pos[subtree] = 0.0
        if scale_masses:
            model.body_mass[subtree] *= SHRINK_SCALE


def _descends_from(model: mujoco.MjModel, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = model.body_parentid[body]
    return False


def observation_labels(model: mujoco.MjModel, skipped_qpos: int, contact_forces: bool) -> list[str]:
    """Name each entry of Gymnasium's observation vector (qpos, qvel, optionally cfrc_ext)."""
    qpos, qvel = [], []
    for j in range(model.njnt):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        jtype = model.jnt_type[j]
        qpos += [f"qpos:{name}:{k}" for k in range(_JOINT_QPOS_SIZE.get(jtype, 1))]
        qvel += [f"qvel:{name}:{k}" for k in range(_JOINT_DOF_SIZE.get(jtype, 1))]
    labels = qpos[skipped_qpos:] + qvel
    if contact_forces:
        for b in range(1, model.nbody):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
            labels += [f"cfrc:{name}:{k}" for k in range(6)]
    return labels


def actuator_joints(model: mujoco.MjModel) -> list[str]:
    return [
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, model.actuator_trnid[a, 0])
        for a in range(model.nu)
    ]


@functools.lru_cache(maxsize=None)
def _layout(xml_path: str, removed: tuple[str, ...], skipped_qpos: int, contact_forces: bool):
    """Index maps from the damaged model's obs/actions into the intact robot's vectors."""
    intact = build_model(xml_path, ())
    damaged = build_model(xml_path, removed)
    full_obs = observation_labels(intact, skipped_qpos, contact_forces)
    obs_index = np.array(
        [full_obs.index(lab) for lab in observation_labels(damaged, skipped_qpos, contact_forces)],
        dtype=np.int64,
    )
    full_act = actuator_joints(intact)
    act_index = np.array([full_act.index(j) for j in actuator_joints(damaged)], dtype=np.int64)
    act_low, act_high = intact.actuator_ctrlrange.astype(np.float32).T
    return len(full_obs), obs_index, act_index, act_low.copy(), act_high.copy()


class _DamagedVelocityMixin:
    """Shared by both robots: limb removal (or shrinking), full-size obs/actions, velocity cost."""

    LIMBS: dict[str, tuple[str, ...]] = {}
    DEFAULT_THRESHOLD: float = 0.0
    _ROOT_QPOS = 0  # root position entries Gymnasium drops with exclude_current_positions_...
    _SHRINK_MOVES_BODIES = False  # damage_mode="shrink" as the paper's code did it, per robot
    _SHRINK_SCALES_MASSES = False

    def __init__(self, damage: str = "nominal", velocity_threshold: float | None = None,
                 damage_mode: str = "remove", **kwargs):
        if damage not in self.LIMBS:
            raise ValueError(
                f"unknown damage {damage!r} for {type(self).__name__}; valid: {', '.join(self.LIMBS)}"
            )
        if damage_mode not in DAMAGE_MODES:
            raise ValueError(f"damage_mode={damage_mode!r}: allowed: {', '.join(DAMAGE_MODES)}")
        self.damage, self.damage_mode = damage, damage_mode
        if kwargs.get("camera_id") is None and kwargs.get("camera_name") is None:
            # Gymnasium's default free camera stays put while the robot runs out of the picture:
            # its models' own "track" camera follows the torso's subtree (damaged bodies too)
            kwargs["camera_name"] = "track"
        self.velocity_threshold = float(
            self.DEFAULT_THRESHOLD if velocity_threshold is None else velocity_threshold
        )
        if not self.velocity_threshold > 0:
            raise ValueError(f"velocity_threshold={velocity_threshold!r}: must be > 0 (m/s)")
        super().__init__(**kwargs)  # Gymnasium's env, which calls _initialize_simulation
        self.observation_space = Box(-np.inf, np.inf, shape=(self._full_obs_size,), dtype=np.float64)
        self.action_space = self._full_action_space
        # Gymnasium's EzPickle recorded its own arguments: record ours so copies rebuild this env
        EzPickle.__init__(self, damage=damage, velocity_threshold=velocity_threshold,
                          damage_mode=damage_mode, **kwargs)

    def _contact_forces_observed(self) -> bool:
        return False

    def _initialize_simulation(self):
        # Gymnasium has set its own options (positions excluded, contact forces) by now
        limbs = self.LIMBS[self.damage]
        removed = limbs if self.damage_mode == "remove" else ()
        model = build_model(self.fullpath, removed)
        if self.damage_mode == "shrink":
            shrink_limbs(model, limbs, self._SHRINK_MOVES_BODIES, self._SHRINK_SCALES_MASSES)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        skipped = self._ROOT_QPOS if self._exclude_current_positions_from_observation else 0
        n_obs, self._obs_index, self._act_index, low, high = _layout(
            self.fullpath, removed, skipped, self._contact_forces_observed()
        )
        self._full_obs_size = n_obs
        self._full_action_space = Box(low=low, high=high, dtype=np.float32)
        # an intact robot's entries map onto themselves: no scatter, no gather per step
        self._obs_identity = np.array_equal(self._obs_index, np.arange(n_obs))
        self._act_identity = np.array_equal(self._act_index, np.arange(len(low)))
        return model, mujoco.MjData(model)

    def _get_obs(self):
        return self._full_obs(super()._get_obs())

    def _full_obs(self, robot_obs):
        """The intact robot's observation vector from this model's own."""
        if self._obs_identity:
            return robot_obs
        obs = np.zeros(self._full_obs_size)
        obs[self._obs_index] = robot_obs
        return obs

    def _robot_step(self, action):
        """Gymnasium's step of the robot; a robot class may put an equal, faster one here."""
        return super().step(action)

    def step(self, action):
        action = np.asarray(action)
        obs, reward, terminated, truncated, info = self._robot_step(
            action if self._act_identity else action[self._act_index])
        velocity = self._velocity(info)
        info["velocity"] = velocity
        info["cost"] = float(velocity > self.velocity_threshold)
        return obs, reward, terminated, truncated, info


class DamagedHalfCheetahVelocityEnv(_DamagedVelocityMixin, HalfCheetahEnv):
    """HalfCheetah-v5; cost 1 when the signed x-velocity exceeds the threshold."""

    LIMBS = {"nominal": (), "back": ("bthigh",), "front": ("fthigh",)}
    DEFAULT_THRESHOLD = 3.2096
    _ROOT_QPOS = 1
    _SHRINK_MOVES_BODIES = True
    _SHRINK_SCALES_MASSES = True

    @staticmethod
    def _velocity(info) -> float:
        return float(info["x_velocity"])


class _NativeAntStep:
    """``ant_step.c``'s step with its buffers and the env's fixed settings (an object, not plain
    data: env snapshots leave it out, and a copy of the env builds its own)."""

    def __init__(self, function, env: AntEnv):
        model = env.model
        skip = 2 if env._exclude_current_positions_from_observation else 0
        contact = env._include_cfrc_ext_in_observation
        n_obs = model.nq - skip + model.nv + (6 * (model.nbody - 1) if contact else 0)
        self.function = function
        self.settings = np.array([env.frame_skip, env._torso_row, *env._healthy_z_range, skip, contact,
                                  *env._contact_force_range], dtype=np.float64)
        self.io = np.zeros(model.nu + 3 + n_obs)  # ant_step.c's layout: action, results, observation
        self.action, self.results, self.obs = np.split(self.io, [model.nu, model.nu + 3])
        self.data = None  # the MjData the addresses below are of

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData, action: np.ndarray):
        """The step's x and y velocity, health (np.bool_) and the robot's own observation (a copy)."""
        if data is not self.data:  # the addresses once per MjData (reading them costs ~0.4 µs each)
            self.data, self.args = data, (model._address, data._address, self.settings.ctypes.data,
                                          self.io.ctypes.data)
        np.copyto(self.action, action)  # the float32 action as float64, as data.ctrl[:] = action
        self.function(*self.args)
        x_velocity, y_velocity, healthy = self.results
        return x_velocity, y_velocity, healthy != 0.0, self.obs.copy()


class DamagedAntVelocityEnv(_DamagedVelocityMixin, AntEnv):
    """Ant-v5 (contact forces observed unless ``include_cfrc_ext_in_observation=False``); cost 1
    when the planar torso speed exceeds the threshold. ``healthy_reward_at_fall=True`` pays the
    healthy reward on the step the ant falls too, as Ant-v4 (the paper's code) does; Ant-v5
    pays it only while healthy."""

    LIMBS = {
        "nominal": (),
        "back": ("back_leg", "right_back_leg"),
        "front": ("front_left_leg", "front_right_leg"),
    }
    DEFAULT_THRESHOLD = 2.6222
    _ROOT_QPOS = 2

    def __init__(self, *args, healthy_reward_at_fall: bool = False, native_step: bool = True, **kwargs):
        self.healthy_reward_at_fall = bool(healthy_reward_at_fall)
        if not isinstance(native_step, bool):
            raise ValueError(f"native_step={native_step!r}: allowed: true, false")
        self.native_step = native_step
        super().__init__(*args, **kwargs)
        # copies rebuild them
        self._ezpickle_kwargs.update(healthy_reward_at_fall=self.healthy_reward_at_fall, native_step=self.native_step)

    @property
    def healthy_reward(self) -> float:
        if self.healthy_reward_at_fall and self._terminate_when_unhealthy:
            return self._healthy_reward  # Ant-v4: float(is_healthy or terminate_when_unhealthy) * reward
        return super().healthy_reward

    def _contact_forces_observed(self) -> bool:
        return self._include_cfrc_ext_in_observation

    def _robot_step(self, action):
        """Gymnasium Ant-v5's step, the same arithmetic in the same order (a test holds it to
        Gymnasium's own, value for value), without its per-step waste: the simulator's part in one
        call to ``ant_step.c`` (``native_step=False``, or no C compiler: the Python copy below),
        the torso's row looked up once instead of by name twice a step, the health check done once
        instead of twice, the contact cost's clip and sum skipped where its weight is 0 (the
        paper's code), and NumPy's calls without their Python wrappers (the same kernels:
        ``np.add.reduce`` is what ``np.sum`` calls, ``q.dot(q)`` what ``np.linalg.norm`` computes
        for a vector)."""
        if action.shape != (self.model.nu,):  # do_simulation's check, without its copy
            raise ValueError(f"Action dimension mismatch. Expected {(self.model.nu,)}, found {action.shape}")
        native = self._native_ant_step
        if native is not None:
            x_velocity, y_velocity, is_healthy, robot_obs = native(self.model, self.data, action)
            observation = self._full_obs(robot_obs)
        else:
            xpos, body = self.data.xpos, self._torso_row
            x_before, y_before = xpos[body, 0], xpos[body, 1]
            self._step_mujoco_simulation(action, self.frame_skip)
            dt = self.dt
            x_velocity, y_velocity = (xpos[body, 0] - x_before) / dt, (xpos[body, 1] - y_before) / dt
            observation = self._get_obs()
            qpos = self.data.qpos
            z_low, z_high = self._healthy_z_range
            # AntEnv.is_healthy's finite check over qpos and qvel (of their concatenation: the same verdict)
            is_healthy = all_finite(qpos) and all_finite(self.data.qvel) and z_low <= qpos[2] <= z_high
        forward_reward = x_velocity * self._forward_reward_weight
        if self.healthy_reward_at_fall and self._terminate_when_unhealthy:
            healthy_reward = self._healthy_reward
        else:
            healthy_reward = is_healthy * self._healthy_reward
        ctrl_cost = self._ctrl_cost_weight * np.add.reduce(action * action)
        contact_cost = self.contact_cost if self._contact_cost_weight != 0 else np.float64(0.0)
        reward = (forward_reward + healthy_reward) - (ctrl_cost + contact_cost)
        qpos = self.data.qpos
        xy = qpos[0:2]
        info = {"x_position": qpos[0], "y_position": qpos[1], "distance_from_origin": np.sqrt(xy.dot(xy)),
                "x_velocity": x_velocity, "y_velocity": y_velocity,
                "reward_forward": forward_reward, "reward_ctrl": -ctrl_cost,
                "reward_contact": -contact_cost, "reward_survive": healthy_reward}
        if self.render_mode == "human":
            self.render()
        return observation, reward, (not is_healthy) and self._terminate_when_unhealthy, False, info

    @functools.cached_property
    def _native_ant_step(self) -> _NativeAntStep | None:
        function = native.ant_step_function() if self.native_step else None
        return None if function is None else _NativeAntStep(function, self)

    @functools.cached_property
    def _torso_row(self) -> int:  # main_body: Gymnasium's id or name of the body whose motion is rewarded
        return self.model.body(self._main_body).id

    @staticmethod
    def _velocity(info) -> float:
        return float(np.hypot(info["x_velocity"], info["y_velocity"]))
