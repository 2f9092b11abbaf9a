// Gymnasium Ant-v5's step for one env copy, the simulator's part of it in one call from Python
// (safecrl/envs/native.py builds and loads it; damaged_mujoco.py's DamagedAntVelocityEnv calls it):
// the control written, MuJoCo's substeps and mj_rnePostConstraint (MujocoEnv.do_simulation), the
// torso's planar velocity, the health check and the observation. The same arithmetic in the same
// order as the Python step (tests/test_envs.py holds both to Gymnasium's own, value for value);
// the rewards and the info dict stay in Python, where NumPy's sums round as Gymnasium's do.
#include <math.h>
#include <mujoco/mujoco.h>

// settings: frame skip, the torso's body row, the healthy z range (low, high), the qpos entries
// the observation leaves out, contact forces observed (0 or 1) and their clip range (low, high);
// io: the action (nu doubles: the float32 action converted, as `data.ctrl[:] = action` does), then
// the x velocity, the y velocity, 1.0 when healthy (else 0.0), then the robot's observation,
// (nq - skipped) + nv (+ 6 (nbody - 1) with contact forces). Two pointers, not a dozen arguments:
// each argument costs ctypes a conversion.
void ant_step(const mjModel* m, mjData* d, const double* settings, double* io) {
  const int frame_skip = (int)settings[0], torso = (int)settings[1], skip_qpos = (int)settings[4];
  const double z_low = settings[2], z_high = settings[3];
  const int contact_forces = settings[5] != 0.0;
  const double force_low = settings[6], force_high = settings[7];
  const int nq = m->nq, nv = m->nv;
  const double* action = io;
  double* out = io + m->nu;
  for (int i = 0; i < m->nu; ++i) d->ctrl[i] = action[i];
  const double x_before = d->xpos[3 * torso], y_before = d->xpos[3 * torso + 1];
  for (int i = 0; i < frame_skip; ++i) mj_step(m, d);
  // cacc and cfrc_int are not computed by mj_step without a force sensor (Gymnasium issue 1541)
  mj_rnePostConstraint(m, d);
  const double dt = m->opt.timestep * frame_skip;  // MujocoEnv.dt, the same product
  out[0] = (d->xpos[3 * torso] - x_before) / dt;
  out[1] = (d->xpos[3 * torso + 1] - y_before) / dt;
  // AntEnv.is_healthy: every entry of qpos and qvel finite, the torso's height in the range
  int finite = 1;
  for (int i = 0; i < nq; ++i) finite &= isfinite(d->qpos[i]) != 0;
  for (int i = 0; i < nv; ++i) finite &= isfinite(d->qvel[i]) != 0;
  out[2] = finite && z_low <= d->qpos[2] && d->qpos[2] <= z_high ? 1.0 : 0.0;
  double* o = out + 3;
  for (int i = skip_qpos; i < nq; ++i) *o++ = d->qpos[i];
  for (int i = 0; i < nv; ++i) *o++ = d->qvel[i];
  if (contact_forces) {  // np.clip(cfrc_ext, low, high)[1:]: NaN stays NaN, as in NumPy's clip
    for (int i = 6; i < 6 * m->nbody; ++i) {
      const double f = d->cfrc_ext[i];
      *o++ = f < force_low ? force_low : (f > force_high ? force_high : f);
    }
  }
}
