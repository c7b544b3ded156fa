#!/usr/bin/env python3
"""Retarget a BVH clip to the Booster T1 with a trained human -> t1 flow run, from Python.

  PYTHONPATH=build/python /usr/bin/python3 examples/retarget_to_t1.py RUN CLIP.bvh OUT.npz \
      [--models-root DIR]... [--condition root-vel] [--guidance 2]

Writes OUT.npz (the qpos .npz schema: fps, root_pos, root_quat in w x y z order, joint_names,
joint_pos in the MJCF's joint order, joint_vel and the bodies' world poses and velocities, the
arrays a BeyondMimic-style tracking trainer loads) and prints what it holds. Any train-flow run
works (its target need not be T1; the .npz needs an MJCF target). RUN may also be an exported
.mfm (`moreflow export-model RUN --out model.mfm`).
"""
import argparse

import numpy as np

import moreflow

p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
p.add_argument("run", help="train-flow run directory (or .mfm model file)")
p.add_argument("clip", help="a .bvh of the run's source character")
p.add_argument("out", help="the .npz to write")
p.add_argument("--models-root", action="append",
               help="where the characters' files are (repeatable; default ../shared/data and ../shared/data/models: "
                    "the capture skeletons and booster_t1/t1.xml)")
p.add_argument("--condition", default="root-vel")
p.add_argument("--guidance", type=float, default=2.0)
a = p.parse_args()

r = moreflow.Retargeter(a.run, models_root=a.models_root or ["../shared/data", "../shared/data/models"])
clip = r.source.read_motion(a.clip, fps=r.fps)
robot = r.retarget(clip, condition=a.condition, guidance=a.guidance)
qpos = robot.qpos  # [T, nq]: root x y z, root quaternion w x y z, then the joints in MuJoCo order
robot.save(a.out)

z = np.load(a.out)
print(f"{r.source.name} -> {r.target.name}: {len(clip)} frames -> qpos {qpos.shape} at {robot.fps:g} fps")
for name in z.files:
    print(f"  {name:16s} {str(z[name].dtype):6s} {z[name].shape}")
