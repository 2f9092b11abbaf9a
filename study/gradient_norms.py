"""How hard the gradient clip binds in a run: resume it from one checkpoint in a scratch copy and
report the gradient norms the clip sees over the next N minibatch steps (the eager step, which
tests/test_compiled.py proves equal to the compiled one). Nothing is written to the run itself.

    python study/gradient_norms.py RUN_DIR CHECKPOINT N
    python study/gradient_norms.py study_runs/cw_paper/P/safe_ewc/seed0 step_000002000000.pt 3000

docs/conventions.md (the critics' L2 term and the clip) quotes its output.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from safecrl.algos import fused
from safecrl.checkpoint import CHECKPOINT_DIR
from safecrl.runner import Runner


class _Enough(Exception):
    pass


def clip_report(run_dir: Path, checkpoint: str, steps: int) -> str:
    scratch = Path(tempfile.mkdtemp(prefix="gradient_norms_")) / "run"
    (scratch / CHECKPOINT_DIR).mkdir(parents=True)
    shutil.copytree(run_dir / "run_config", scratch / "run_config")
    shutil.copy(run_dir / CHECKPOINT_DIR / checkpoint, scratch / CHECKPOINT_DIR / checkpoint)
    cfg = OmegaConf.load(scratch / "run_config" / "config.yaml")
    cfg.algo.compile = False  # the eager step: its norms can be read before it clips
    norms: list[list[float]] = []
    max_norm = [0.0]
    eager_step = fused.FlatNetworks.step

    def recording_step(self, networks=slice(0, 3)):
        grads = self.grads.view(3, self.segment)
        norms.append([float(torch.linalg.vector_norm(grads[row])) for row in range(3)])
        max_norm[0] = self.max_grad_norm
        if len(norms) >= steps:
            raise _Enough
        return eager_step(self, networks)

    fused.FlatNetworks.step = recording_step
    try:
        Runner(cfg, scratch, resume=True).run()
    except _Enough:
        pass
    finally:
        fused.FlatNetworks.step = eager_step
        shutil.rmtree(scratch.parent, ignore_errors=True)
    per_net = np.array(norms)
    joint = np.sqrt((per_net ** 2).sum(axis=1))
    medians = ", ".join(f"{name} {value:.3g}" for name, value in
                        zip(("actor", "reward critic", "cost critic"), np.median(per_net, axis=0)))
    return (f"{run_dir} from {checkpoint}, {len(norms)} minibatch steps: joint norm above {max_norm[0]:g} "
            f"in {np.mean(joint > max_norm[0]):.0%} of them; median joint norm {np.median(joint):.3g}; "
            f"median per network: {medians}")


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    print(clip_report(Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])))
