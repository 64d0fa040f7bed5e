"""Peak memory of simulate_batch with every series, in memory or written to disk in chunks.

    /usr/bin/time -v python docs/scripts/batch_memory.py --runs 10000
    /usr/bin/time -v python docs/scripts/batch_memory.py --runs 10000 --out /tmp/batch

("Maximum resident set size" of /usr/bin/time -v is the peak.) The Volksbot on the
paper's circle, sigma under position priority, 10 s at 100 Hz, seeded random starts; each
run's series are read back once (result(i)) so that the lazy result is used as a user
would.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))  # this clone's qpguide, not another installed one

import qpguide  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--out", help="folder: write the series in chunks (default: in memory)")
    ap.add_argument("--chunk", type=int, help="runs per chunk (with --out)")
    args = ap.parse_args()
    robot = qpguide.load_robot(ROOT / "models" / "volksbot.toml")
    law = qpguide.make_controller("sigma", robot, priority="position")
    ref = qpguide.references.circle(radius=1.0, speed=0.2, heading=0.0)
    rng = np.random.default_rng(1)
    poses = np.column_stack([rng.uniform(-2, 2, args.runs), rng.uniform(-2, 2, args.runs),
                             rng.uniform(-np.pi, np.pi, args.runs)])
    t0 = time.perf_counter()
    if args.out:
        batch = qpguide.simulate_batch(robot, law, ref, poses, args.duration, out=args.out,
                                       chunk=args.chunk)
    else:
        batch = qpguide.simulate_batch(robot, law, ref, poses, args.duration)
    worst = max(float(np.abs(batch.result(i).e_r).max()) for i in range(len(batch)))
    print(f"{len(batch)} runs of {args.duration} s in {time.perf_counter() - t0:.1f} s; "
          f"largest |e_r| {worst:.4f} m")


if __name__ == "__main__":
    main()
