#!/usr/bin/env python3
"""Mean success (and length) per setting and env over seeds, from sweep.py's lines."""
import json, sys, collections, statistics as st
rows = [json.loads(l) for f in sys.argv[1:] for l in open(f)]
envs = ["GridWorld-v0", "grid_maps_four_rooms.txt", "grid_maps_maze.txt", "KeyDoor-v0", "MountainCar-v0"]
by = collections.defaultdict(list)
for r in rows: by[(r["cfg"], r["env"])].append(r)
cfgs = list(dict.fromkeys(r["cfg"] for r in rows))
print("| setting | " + " | ".join(e.replace("grid_maps_", "").replace(".txt", "") for e in envs) + " | mean |")
print("|---|" + "---|" * (len(envs) + 1))
for c in cfgs:
    cells, means = [], []
    for e in envs:
        rs = by.get((c, e), [])
        if not rs: cells.append("–"); continue
        s = [100 * r["success"] for r in rs]
        m = st.mean(s); means.append(m)
        cells.append(f"{m:.1f} ({' / '.join(f'{x:.0f}' for x in s)}) · {st.mean(r['length'] for r in rs):.1f}")
    print(f"| `{c}` | " + " | ".join(cells) + f" | {st.mean(means):.1f} |" if len(means) == len(envs) else f"| `{c}` | " + " | ".join(cells) + " | – |")
