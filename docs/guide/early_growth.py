"""Which actuation imperfection makes the position error grow in the first seconds?

The paper's hardware run shows the position error growing "in the very first seconds"
even under position priority; the rigid-body dynamics and the contact physics do not
produce it. This script runs the paper's robot and start (the Volksbot, the circle of
radius 1 m at 0.2 m/s with heading 0, from (-1 m, -1 m, 90 deg)) with the sigma law under
both priorities, on the dynamic plant with PID wheel servos and the paper's kind of
sensing (odometry corrected by a 30 Hz camera, fixes 33 ms old with 5 mm and 0.01 rad of
noise, as in studies/tune_paper.toml), and sweeps one mechanism at a time:

- a dead time at the start (``start_delay``, 0 to 0.6 s);
- a persistent actuation latency (``actuation_delay``, 0 to 0.1 s, and 0.5 s to compare
  with a start delay of the same size);
- slow wheel servos (the PID's ``bandwidth``, 30 down to 0.5 rad/s).

For each run it prints the growth of the position error above its initial value, when
the error peaks, and the settling times of both errors (10 mm, 0.01 rad; "-" if not
settled by the end). Run from the repository root::

    python docs/guide/early_growth.py            # the dynamic plant, about a minute
    python docs/guide/early_growth.py --mujoco   # also two MuJoCo runs per priority
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from qpguide import load_robot, make_controller, simulate  # noqa: E402
from qpguide.metrics import compute_metrics  # noqa: E402
from qpguide.references import circle  # noqa: E402

POSE0 = (-1.0, -1.0, math.radians(90.0))
DURATION = 15.0  # [s]
SENSING = {"feedback": "odometry+camera", "camera_rate": 30.0, "camera_delay": 0.033,
           "camera_noise": (0.005, 0.01), "seed": 1}
SWEEP: list[tuple[str, dict]] = [
    ("nominal", {}),
    *[(f"start_delay {d:.1f} s", {"start_delay": d}) for d in (0.2, 0.4, 0.5, 0.6)],
    *[(f"actuation_delay {d:.2f} s", {"actuation_delay": d}) for d in (0.02, 0.05, 0.1, 0.5)],
    *[(f"pid bandwidth {b:g} rad/s", {"lowlevel_options": {"bandwidth": b}})
      for b in (5.0, 2.0, 1.0, 0.5)],
]


def run(plant: str, priority: str, options: dict) -> str:
    robot = load_robot(ROOT / "models" / "volksbot.toml")
    law = make_controller("sigma", robot, priority=priority, kr=2.0, kphi=2.0)
    t0 = time.perf_counter()
    res = simulate(robot, law, circle(1.0, 0.2), POSE0, DURATION, 0.01, plant=plant,
                   lowlevel="pid", **SENSING, **options)
    m = compute_metrics(res)
    k = int(res.e_r.argmax())

    def settle(v: float) -> str:
        return "-" if math.isnan(v) else f"{v:5.2f}"

    return (f"growth {1e3 * m.growth_e_r:6.1f} mm (peak at {res.t[k]:4.2f} s)  settle "
            f"position {settle(m.settle_position)} s, heading {settle(m.settle_heading)} s, "
            f"final e_r {1e3 * m.final_e_r:5.1f} mm  [{time.perf_counter() - t0:.1f} s]")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mujoco", action="store_true", help="also run MuJoCo")
    args = parser.parse_args()
    cases = [("dynamic", label, opts) for label, opts in SWEEP]
    if args.mujoco:
        cases += [("mujoco", label, opts) for label, opts in SWEEP
                  if label in ("nominal", "start_delay 0.5 s")]
    for priority in ("position", "heading"):
        print(f"sigma, {priority} priority (initial e_r 2236 mm, e_phi 90 deg)")
        for plant, label, opts in cases:
            print(f"  {plant:8s} {label:26s} {run(plant, priority, opts)}", flush=True)


if __name__ == "__main__":
    main()
