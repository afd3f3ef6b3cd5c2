"""Fly an export of formation-planner with Crazyswarm2 (not run by the tests; they only check
that it compiles). Make the files first, with the plan's request so the export is certified:

    formation plan request.json --out plan.json
    formation export plan.json --request request.json --out traj --altitude 1.0 \\
        --takeoff 0.3 --land

Every ``traj/robot_NNN.csv`` is robot NNN's ``uav_trajectory`` file (robots in the request's
start order): a vertical climb from 0.3 m to 1.0 m above its start, the plan at 1.0 m, and a
vertical descent above its goal to 0.3 m. The coordinates are absolute (the plan's frame), so
the trajectory starts with ``relative=False``; each Crazyflie must stand on the floor below its
start, in the same order as ``allcfs.crazyflies`` (name them in crazyflies.yaml to match).

Run with Crazyswarm2's Python API (``crazyflie_py``), from a sourced ROS 2 workspace:

    python3 docs/crazyswarm2_fly.py traj
"""

import sys
from pathlib import Path

import numpy as np
from crazyflie_py import Crazyswarm
from crazyflie_py.uav_trajectory import Trajectory

TAKEOFF_HEIGHT = 0.3  # m: the export's --takeoff
TAKEOFF_DURATION = 3.0  # s


def main() -> None:
    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "traj")
    files = sorted(folder.glob("robot_*.csv"))
    swarm = Crazyswarm()
    timer = swarm.timeHelper
    allcfs = swarm.allcfs
    if len(files) != len(allcfs.crazyflies):
        raise SystemExit(f"{len(files)} trajectory files for {len(allcfs.crazyflies)} Crazyflies")

    trajectories = []
    for cf, path in zip(allcfs.crazyflies, files, strict=True):
        trajectory = Trajectory()
        trajectory.loadcsv(str(path))
        cf.uploadTrajectory(0, 0, trajectory)  # trajectory id 0, offset 0 in its memory
        trajectories.append(trajectory)
    duration = max(t.duration for t in trajectories)

    # The firmware's take-off to the height the files' climb starts from.
    allcfs.takeoff(targetHeight=TAKEOFF_HEIGHT, duration=TAKEOFF_DURATION)
    timer.sleep(TAKEOFF_DURATION + 1.0)
    for cf, trajectory in zip(allcfs.crazyflies, trajectories, strict=True):
        start = trajectory.eval(0.0).pos
        if np.linalg.norm(np.asarray(cf.initialPosition[:2]) - start[:2]) > 0.1:
            print(f"warning: {cf.prefix} is not below its start {start[:2]}")

    # Absolute coordinates: relative=False (Crazyswarm's default True would shift them).
    allcfs.startTrajectory(0, timescale=1.0, reverse=False, relative=False)
    timer.sleep(duration + 1.0)

    # The files end TAKEOFF_HEIGHT above each goal: the firmware's landing from there.
    allcfs.land(targetHeight=0.04, duration=TAKEOFF_DURATION)
    timer.sleep(TAKEOFF_DURATION + 1.0)


if __name__ == "__main__":
    main()
