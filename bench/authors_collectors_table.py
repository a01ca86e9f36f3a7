"""Table 1's statistics of recollected datasets beside the authors' committed files.

For each env, one Markdown table: the committed file's figure, then the mean ± standard
deviation (n − 1) over the seeds of each study directory and the seeds' range. The
figures come from `mad data info --json`: trajectories, transitions, states per trajectory
(transitions + 1; Table 1's CartPole columns), and the env's return per trajectory.

usage: python bench/authors_collectors_table.py COMMITTED_DIR LABEL=STUDY_DIR [LABEL=STUDY_DIR...]

COMMITTED_DIR holds the converted committed files (<Env>.npz, branch authors-data's
data/authors/); each STUDY_DIR holds ENV/sSEED.npz (bench/authors_collectors.sh). Needs
`cargo build --release -p mad-cli` (MAD overrides the binary). Standard library only.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

MAD = os.environ.get("MAD", "target/release/mad")

# Env (a study directory's name) -> its committed file; other study directories of an env.
ENVS = {
    "CartPole-v0": "CartPole.npz",
    "MountainCar-v0": "MountainCar.npz",
    "Acrobot-v1": "Acrobot.npz",
    "Pendulum-v0": "Pendulum.npz",
}
VARIANTS = {"Acrobot-v1": ["Acrobot-v1-dqn_acrobot"]}

ROWS = [
    ("trajectories", lambda s: s["n_trajectories"], "{:.0f}"),
    ("transitions", lambda s: s["n_transitions"], "{:.0f}"),
    ("states per trajectory, mean", lambda s: s["mean_length"] + 1, "{:.2f}"),
    ("states per trajectory, max", lambda s: s["max_length"] + 1, "{:.1f}"),
    ("states per trajectory, min", lambda s: s["min_length"] + 1, "{:.1f}"),
    ("return, mean", lambda s: s["mean_trajectory_reward"], "{:.2f}"),
    ("return, max", lambda s: s["max_trajectory_reward"], "{:.2f}"),
    ("trajectories terminated", lambda s: s["n_terminated"], "{:.1f}"),
]


def info(path: Path) -> dict:
    out = subprocess.run([MAD, "data", "info", "--json", str(path)], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def seeds(directory: Path) -> list[dict]:
    files = sorted(directory.glob("s*.npz"), key=lambda p: int(p.stem[1:]))
    return [info(f) for f in files]


def summary(values: list[float], fmt: str) -> str:
    if not values:
        return "—"
    mean = statistics.fmean(values)
    std = statistics.stdev(values) if len(values) > 1 else 0.0
    lo, hi = min(values), max(values)
    return f"{fmt.format(mean)} ± {fmt.format(std)} [{fmt.format(lo)}, {fmt.format(hi)}]"


def main() -> None:
    if len(sys.argv) < 3 or any("=" not in a for a in sys.argv[2:]):
        sys.exit(__doc__)
    committed = Path(sys.argv[1])
    studies = [tuple(a.split("=", 1)) for a in sys.argv[2:]]
    for env, file in ENVS.items():
        columns = []
        for label, directory in studies:
            for name in [env] + VARIANTS.get(env, []):
                d = Path(directory) / name
                if d.is_dir():
                    tag = label if name == env else f"{label}, {name.removeprefix(env + '-')}"
                    columns.append((tag, seeds(d)))
        ref = info(committed / file)
        print(f"### {env}\n")
        print("| statistic | committed | " + " | ".join(f"{t} ({len(s)} seeds)" for t, s in columns) + " |")
        print("|---" * (2 + len(columns)) + "|")
        for name, get, fmt in ROWS:
            cells = [summary([float(get(x)) for x in s], fmt) for _, s in columns]
            print(f"| {name} | {fmt.format(float(get(ref)))} | " + " | ".join(cells) + " |")
        print()


if __name__ == "__main__":
    main()
