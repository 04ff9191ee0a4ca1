"""Real-time factor of the MuJoCo plant (ff_physics) on one core, next to the kinematic plant's.

Each plant runs SIMULATED seconds of ff_sim's scripted joint motion, ticked as ff_sim ticks it (a command
and ``step(0.01)`` per tick, 100 Hz); the MuJoCo plant at its chosen step and at 0.01 s. The real-time
factor is simulated time over CPU time (one thread: MuJoCo's step is single-threaded), so that other
processes on the machine change it less than wall time; both are reported.
Usage: python bench/bench_physics.py
"""

import sys
import time

import numpy as np

SIMULATED = 20.0
TICK = 0.01


def run() -> list[dict]:
    from ff_kinematics import FreeFloatingRobot, TargetSatellite, TumblingTarget
    from ff_kinematics.simulation import Simulation, sinusoidal_joint_rates
    from ff_physics import MujocoSimulation
    from ff_physics.plant import TIMESTEP

    satellite = TargetSatellite.reference()
    amplitudes = np.radians([4.5, 3.0, 4.0, 2.5, 3.5, 2.0, 1.0])
    periods = np.array([20.0, 15.0, 17.0, 11.0, 13.0, 7.0, 9.0])
    base = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    rows = []
    for name in ("tecsas", "tecsas_rw"):
        robot = FreeFloatingRobot.reference(name)
        q0 = np.zeros(robot.n)
        for label, step in (("kinematic (RK4)", TICK), ("mujoco", TIMESTEP), ("mujoco", TICK)):
            target = TumblingTarget.uniform_spin(satellite, [2.0, 0, 0, 0, 0, 0, 1], np.radians(4))
            if label == "mujoco":
                plant = MujocoSimulation(robot, target, q0, base, timestep=step)
            else:
                plant = Simulation(robot, target, q0, base)
            rates = np.zeros(robot.n)
            wall, cpu = time.perf_counter(), time.process_time()
            for k in range(round(SIMULATED / TICK)):
                rates[:7] = sinusoidal_joint_rates(k * TICK, amplitudes, periods, np.zeros(7))
                plant.command(rates)
                plant.step(TICK)
            wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
            rows.append(
                {
                    "robot": name,
                    "plant": label,
                    "step (s)": step,
                    "simulated (s)": SIMULATED,
                    "cpu (s)": cpu,
                    "wall (s)": wall,
                    "real-time factor (cpu)": SIMULATED / cpu,
                    "real-time factor (wall)": SIMULATED / wall,
                    "us per step": cpu / (SIMULATED / step) * 1e6,
                }
            )
    return rows


if __name__ == "__main__":
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parent))
    from run_all import format_table

    print(format_table(run()))
