"""Execute plans in MuJoCo: models generated from the robots' Pinocchio models (`model`), plans
(`plan`), controllers (`controllers`, `mpc`), the simulation loop and its report (`run`, `report`).
See docs/simulation.md.

>>> from locomo import sim
>>> plan = sim.plan.solve_scenario("anymal_trot")
>>> arrays, report = sim.run.simulate(plan, "mpc")     # report["fell"], report["final_base_error_m"] …
"""
import os

# Off-screen rendering (GIFs) without a display goes through EGL; MuJoCo reads this when first imported.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

from . import controllers, model, mpc, plan, run  # noqa: E402,F401

simulate = run.simulate
