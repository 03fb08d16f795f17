"""Where a batch runs and what it costs: the devices and the backend (`select`), and the plan's size and estimated
run time on them (`estimate`)."""

from __future__ import annotations

import dataclasses

import jax

from ..core.config import SweepConfig
from ..core.grid import FlatGrid
from ..robots import Robot, get_robot
from .backends import describe_devices, pick_devices, resolve_backend, simulator_name
from .plan import PLAN_BYTES_PER_CONFIG, bytes_per_config, make_plan

# Measured configuration-steps per second of the leg (BENCHMARKS.md: 2-core CPU; one H100 in 65 536-row chunks),
# for estimates only.
ESTIMATED_THROUGHPUT = {("cpu", "native"): 2.9e5, ("cpu", "mjx"): 2.6e5, ("cpu", "pybullet"): 2.5e4,
                        ("gpu", "mjx"): 9.8e7}


@dataclasses.dataclass(frozen=True)
class Machine:
    """The devices of one platform a batch is sharded over and the backend that runs it ('mjx', 'native' or
    'pybullet')."""

    devices: tuple[jax.Device, ...]
    backend: str

    @property
    def platform(self) -> str:
        return self.devices[0].platform

    @property
    def description(self) -> str:
        """The devices as reports name them, e.g. 'cpu (x86_64, 2 cores)' or 'gpu (NVIDIA H100) x 2'."""
        return describe_devices(list(self.devices))

    @property
    def simulator(self) -> str:
        """The simulator and its precision, e.g. 'MuJoCo C (float64)'."""
        return simulator_name(self.backend)

    @property
    def key(self) -> str:
        """What of the machine decides results ('backend@platform'): stored batches are keyed by it."""
        return f"{self.backend}@{self.platform}"

    def throughput(self) -> float:
        """Estimated configuration-steps per second (the leg's measured rate, times the devices)."""
        rate = ESTIMATED_THROUGHPUT.get((self.platform, self.backend), ESTIMATED_THROUGHPUT[("cpu", "mjx")])
        return rate * len(self.devices)


def select(device: str | None = None, backend: str | None = "auto", n_devices: int | None = None) -> Machine:
    """device: 'cpu', 'gpu' or None (JAX's default: the GPUs when visible); n_devices: the first n (default all);
    backend: 'mjx', 'native' (MuJoCo C, CPU only), 'pybullet' (the paper's engine; CPU only; the bench extra) or
    'auto' (the fastest measured for the device: native on a CPU,
    MJX on a GPU). Bad values raise ConfigError naming the field."""
    devs = pick_devices(device, n_devices)
    return Machine(devices=tuple(devs), backend=resolve_backend(backend, devs[0]))


@dataclasses.dataclass(frozen=True)
class Estimate:
    """The size of a batch's plan on a machine and its estimated run time."""

    n_configs: int  # configurations asked for
    n_runs: int  # distinct simulations among them (after dedupe)
    n_references: int  # λ = 1 reference runs of the pre-pass (0 for an absolute band)
    n_chunks: int
    chunk_size: int
    padding_rows: int
    bytes_per_config: int  # device memory per row of a chunk (trajectory, ring buffers, working set)
    simulation_s: float  # estimated seconds of simulation, without compile
    host_bytes: int = 0  # host memory the plan itself takes (its flat axes, run starts, reference pass)

    @property
    def n_simulations(self) -> int:
        return self.n_runs + self.n_references


def estimate(config: SweepConfig, machine: Machine, *, robot: Robot | str | None = None, grid: FlatGrid | None = None,
             flat_range: tuple[int, int] | None = None, dedupe: bool = True) -> Estimate:
    """The plan of `grid` (default: the config's grid, or its flat range [lo, hi)) on `machine`, without running."""
    robot = get_robot(robot if robot is not None else config.robot)
    plan = make_plan(config, robot, list(machine.devices), grid, flat_range, dedupe=dedupe)
    chunks = plan.chunks
    lo = int(plan.run_starts[0]) if plan.n_runs else plan.hi
    rows = chunks.n_chunks * chunks.chunk_size
    return Estimate(n_configs=plan.hi - lo, n_runs=plan.n_runs, n_references=plan.n_refs, n_chunks=chunks.n_chunks,
                    chunk_size=chunks.chunk_size, padding_rows=rows - chunks.total_rows,
                    bytes_per_config=bytes_per_config(config.n_steps, robot, plan.history_len),
                    host_bytes=plan.grid.size * PLAN_BYTES_PER_CONFIG,
                    simulation_s=rows * config.n_steps / machine.throughput())
