"""One configuration of any robot on MJX or MuJoCo C, batched over a flat grid; its public API is this module.

`select` picks the devices and the backend, `estimate` prices a batch, `run` / `run_to_file` run it keeping what a
`SaveAt` names and return a `SweepResult`; `run_stored` runs one batch of a resumable job. `plain_rollout` is the
independent plain-Python reference (a `mujoco.mj_step` loop with an event-queue controller).
"""

from .api import (Provenance, SaveAt, SweepResult, dry_run_report, run, run_stored, run_sweep, run_to_file,
                  simulate_points, sweep_to_file, validate, viable_share)
from .backends import TRAJ_STRIDE
from .machine import Estimate, Machine, estimate, select
from .oracle import plain_rollout

__all__ = ["Estimate", "Machine", "Provenance", "SaveAt", "SweepResult", "TRAJ_STRIDE", "dry_run_report", "estimate",
           "plain_rollout", "run", "run_stored", "run_sweep", "run_to_file", "select", "simulate_points",
           "sweep_to_file", "validate", "viable_share"]
