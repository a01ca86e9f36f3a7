"""Does PointMaze go through the shared harness unchanged? Runs generate, train, eval (Algorithm 1
and the graph planner) and table with the mad.ogbench found under PACKAGE, writing every
file into OUT; run it with two checkouts' python/ folders and compare the two OUTs byte
for byte (only `train.json`'s data path and the episodes' wall times may differ).

    git archive OLD python/mad | tar -x -C /tmp/old && cp python/mad/_mad.abi3.so /tmp/old/python/mad/
    python bench/ogbench_harness_check.py /tmp/old/python /tmp/eq-old
    python bench/ogbench_harness_check.py python /tmp/eq-new
    for f in $(cd /tmp/eq-new && find . -type f); do cmp -s /tmp/eq-old/$f /tmp/eq-new/$f || echo "differs: $f"; done
"""
import json
import sys
from pathlib import Path

import numpy as np
which, out = sys.argv[1], Path(sys.argv[2])
sys.path.insert(0, which)
from mad.ogbench import datasets  # noqa: E402
from mad.ogbench.__main__ import main  # noqa: E402
from mad.ogbench.table import render  # noqa: E402

out.mkdir(parents=True, exist_ok=True)
for name in ["pointmaze-medium-navigate-v0", "pointmaze-teleport-stitch-v0"]:
    a = datasets.collect(name, 7, episodes=3, episode_rows=40, progress=False)
    np.savez(out / f"{name}.npz", **{f"{s}_{k}": v for s, d in a.items() for k, v in d.items()})
assert main(["generate", "--dataset", "pointmaze-medium-navigate-v0", "--seed", "1", "--out", str(out/"d.npz"),
             "--episodes", "20", "--episode-rows", "51", "--overwrite"]) == 0
assert main(["train", "--data", str(out/"d.npz"), "--out", str(out/"run"), "--steps", "300", "--dynamics-steps", "100", "--overwrite"]) == 0
assert main(["eval", "--model", str(out/"run"), "--dataset", "pointmaze-medium-navigate-v0", "--tasks", "1,3",
             "--episodes-per-task", "2", "--max-steps", "60", "--out", str(out/"ev"), "--overwrite"]) == 0
assert main(["eval", "--model", str(out/"run"), "--dataset", "pointmaze-medium-navigate-v0", "--tasks", "2",
             "--episodes-per-task", "2", "--max-steps", "60", "--planner", "graph", "--action-repeat", "2", "--out", str(out/"ev2"), "--overwrite"]) == 0
s1 = json.loads((out/"ev"/"eval.json").read_text())
s2 = json.loads((out/"ev2"/"eval.json").read_text())
(out/"table.md").write_text(render([s1, s2]))
