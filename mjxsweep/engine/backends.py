"""The three backends of the engine behind one signature: host preparation of a robot for a config, the traced
parameters of a flat batch, and `make_backend` -> `Backend(run, summarize, ...)`: MJX (a compiled jit(vmap(rollout))
and its on-device summary, through the program cache, sharded over devices), MuJoCo C (native.py) or
PyBullet (pybullet_backend.py, the paper's engine)."""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import platform
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from ._mjx import mjx
from ..core.config import SPREADS, ConfigError, SweepConfig  # SPREADS: spread_draws' order
from ..core.controller import ControlParams
from .fast_step import FastOptions
from ..core.grid import FlatGrid, period_steps
from ..core.loop_noise import LoopNoise, drop_keys, spread_draws
from ..core.metrics import Accumulators, Criteria
from .pybullet_backend import PyBulletBackend, available as pybullet_available, require as require_pybullet, \
    version as pybullet_version
from .native import NativeBackend, native_model
from .plan import SweepPlan
from .program_cache import cache_dir as program_cache_dir, compiled_program, model_bytes
from ..robots import Robot
from .rollout import ModelOptions, RunOutput, RunParams, RunSpec, rollout, run_metrics

BACKENDS = ("mjx", "native", "pybullet")
MAX_TRAJ_PER_CHUNK = 64  # static number of trajectory rows a chunk can return
TRAJ_STRIDE = 10  # kept trajectories are decimated to every 10th physics step
PYTREES = (RunParams, ControlParams, ModelOptions, LoopNoise, RunOutput, Accumulators, Criteria)  # for the program cache's serialisation


@dataclasses.dataclass(frozen=True)
class Simulator:
    """One robot prepared for a config: the compiled MuJoCo model, its release state and the static spec."""

    mj_model: mujoco.MjModel
    qpos0: np.ndarray
    spec: RunSpec


def prepare(config: SweepConfig, robot: Robot, history_len: int, platform_name: str = "cpu", *, native: bool = False,
            record: tuple[str, ...] = (), snapshot_steps: tuple[int, ...] = (), traj_stride: int = TRAJ_STRIDE
            ) -> Simulator:
    """Load the robot's model (for MJX, or with MuJoCo C's sensors), resolve its layout, check that its feet start
    above the floor, and build the release state (knees at the spring's rest angle) and the static spec."""
    mj_model = native_model(robot, config.model or None, config.timestep_s) if native else \
        robot.load(config.model or None, timestep_s=config.timestep_s)
    layout = check_release(config, robot, mj_model)
    q_ref = math.radians(config.knee_rest_deg)
    qpos0 = robot.release_qpos(mj_model, layout, config.drop_height_m[0], q_ref)
    jitter, candidates = loop_bounds(config)
    spec = RunSpec(robot=robot, layout=layout, n_steps=config.n_steps, history_len=history_len + jitter,
                   final_steps=max(1, int(round(config.final_window_s / config.timestep_s))), dt=config.timestep_s,
                   record=record, snapshot_steps=snapshot_steps,
                   fast=FastOptions(unroll_line_search=platform_name != "cpu"),  # CPU: 1.6x slower unrolled
                   candidates=candidates, spreads=config.spreads)
    return Simulator(mj_model=mj_model, qpos0=qpos0, spec=spec)


def check_release(config: SweepConfig, robot: Robot, mj_model: mujoco.MjModel | None = None):
    """The robot's layout, after checking that its feet start above the floor at every drop height (ConfigError)."""
    mj_model = mj_model or robot.load(config.model or None, timestep_s=config.timestep_s)
    layout = robot.layout(mj_model)
    q_ref = math.radians(config.knee_rest_deg)
    lowest = layout.standing_height(q_ref)
    if min(config.drop_height_m) < lowest:
        raise ConfigError(f"drop_height_m: {min(config.drop_height_m)!r} is out of range; allowed: {lowest:.3f} .. "
                          f"10 m (the {robot.name}'s feet must start above the floor)")
    stiffest = layout.max_stiffness(mj_model, q_ref)
    if max(config.k_total) > stiffest:
        raise ConfigError(f"k_total: {max(config.k_total)!r} is out of range; allowed: 0 < k_total <= {stiffest:.0f} "
                          f"Nm/rad for the {robot.name} at timestep_s = {config.timestep_s:g} s (a stiffer explicit knee "
                          "spring is numerically unstable in free flight; the limit grows as 1/timestep_s²)")
    # the model spreads: the stiffest drawn knee on the lightest drawn model (the limit scales with the inertia)
    drawn_k = max(config.k_total) * (1 + 3 * config.k_total_spread) * max(max(config.active_gain), 1.0)
    drawn_limit = stiffest * (1 - 3 * config.mass_spread)
    if config.spreads and drawn_k > drawn_limit:
        raise ConfigError(f"k_total_spread: {config.k_total_spread!r} is out of range here; the stiffest drawn knee, "
                          f"k_total * max(1, active_gain) * (1 + 3 k_total_spread) = {drawn_k:.0f} Nm/rad, must stay "
                          f"below {drawn_limit:.0f} Nm/rad, the lightest drawn model's limit (x (1 - 3 mass_spread)) "
                          f"for the {robot.name} at timestep_s = {config.timestep_s:g} s; use smaller spreads or a "
                          "smaller k_total")
    if max(config.k_total) * max(config.active_gain) > stiffest:
        raise ConfigError(f"active_gain: {max(config.active_gain)!r} is out of range; allowed: active_gain * k_total <= "
                          f"{stiffest:.0f} Nm/rad for the {robot.name} at timestep_s = {config.timestep_s:g} s (the "
                          "active law is explicit too)")
    if max(config.hip_servo_kp) > 0 and (not layout.hip_equalities or mj_model.neq != len(layout.hip_equalities)):
        raise ConfigError(f"hip_servo_kp: {max(config.hip_servo_kp)!r} needs a model whose equalities are exactly the "
                          f"hip couplings hip = -knee/2 (the {robot.name}'s model has {mj_model.neq} equalities, "
                          f"{len(layout.hip_equalities)} of them hip couplings)")
    return layout


def loop_bounds(config: SweepConfig) -> tuple[int, int]:
    """The stochastic loop's jitter bound J in steps (uniform: its half-width; normal: 3σ, rounded up) and how many
    samples can arrive at one step (2·J // P_min + 2); (0, 0) when the loop is deterministic (config.noisy_loop)."""
    if not config.noisy_loop:  # the model spreads alone keep the deterministic controller
        return 0, 0
    steps = config.delay_jitter_ms * 1e-3 / config.timestep_s
    jitter = int(math.ceil(3.0 * steps - 1e-9)) if config.jitter_dist == "normal" else int(round(steps))
    p_min = int(np.min(period_steps(np.array(config.freq_hz), config.timestep_s)))
    return jitter, 2 * jitter // max(p_min, 1) + 2


@jax.jit
def _drop_keys(seed, cells, samples):
    return jax.vmap(drop_keys, in_axes=(None, 0, 0))(seed, cells, samples)


_spread_draws = jax.jit(jax.vmap(spread_draws))


def keys_of(config: SweepConfig, grid: FlatGrid) -> tuple[np.ndarray, np.ndarray]:
    """Each row's loop and model keys ((n, 2) uint32 each): from the seed, the row's own values (FlatGrid.cell_hash)
    and its sample index; zeros when nothing is drawn."""
    if not config.stochastic:
        z = np.zeros((grid.size, 2), np.uint32)
        return z, z
    loop, model = _drop_keys(np.uint32(config.seed), grid.cell_hash(),
                             np.maximum(grid.sample_index(), 0).astype(np.uint32))
    return np.asarray(loop), np.asarray(model)


def loop_noise(config: SweepConfig, grid: FlatGrid, keys: np.ndarray) -> LoopNoise:
    """The stochastic loop's traced parameters of a flat batch: each row keyed by its own loop key (keys_of)."""
    n = grid.size
    jitter, _ = loop_bounds(config)
    steps = config.delay_jitter_ms * 1e-3 / config.timestep_s
    full = lambda x, t=np.float32: jnp.asarray(np.full(n, x, t))
    return LoopNoise(key=jnp.asarray(keys), jitter_steps=full(steps if config.jitter_dist == "normal" else jitter),
                     jitter_normal=full(config.jitter_dist == "normal", bool), jitter_max=full(jitter, np.int32),
                     noise_rad=full(math.radians(config.sensor_noise_deg)),
                     resolution_rad=full(math.radians(config.encoder_resolution_deg)), loss=full(config.command_loss))


def model_scales(config: SweepConfig, grid: FlatGrid, keys: np.ndarray) -> dict[str, np.ndarray]:
    """Each row's relative model from its model key (keys_of): key -> (n,) float32 factor 1 + σ·ε (ε: the drop's
    truncated normal draw); 1 for every spread that is off and for the nominal rows (sample −1, the λ = 1
    references)."""
    n = grid.size
    if not config.spreads:
        return {k: np.ones(n, np.float32) for k in SPREADS}
    eps = np.array(_spread_draws(keys))
    eps[grid.sample_index() < 0] = 0.0
    sigma = np.array([getattr(config, k) for k in SPREADS], np.float32)
    scale = (1.0 + sigma * eps).astype(np.float32)
    return {k: scale[:, i] for i, k in enumerate(SPREADS)}


def run_params(config: SweepConfig, grid: FlatGrid) -> RunParams:
    """Traced parameters (leaves of shape (n,)) of a flat batch, each drop's model spreads applied."""
    loop_keys, model_keys = keys_of(config, grid)
    scales = model_scales(config, grid, model_keys)
    lam = grid.lam.astype(np.float32)
    k = grid.k_total.astype(np.float32) * scales["k_total_spread"]  # × 1 exactly when no spread is on
    full = lambda x: jnp.asarray(np.full(lam.shape, x, np.float32))
    opt = lambda name: jnp.asarray(grid.option(name), jnp.float32)
    q_ref = np.full(lam.shape, math.radians(config.knee_rest_deg), np.float32)
    return RunParams(
        k_passive=jnp.asarray(lam * k),
        control=ControlParams(k_active=jnp.asarray((1.0 - lam) * k * grid.option("active_gain")),
                              d_active=jnp.asarray((1.0 - lam) * grid.option("active_kd_nms")),
                              q_ref=jnp.asarray(q_ref),
                              delay_steps=jnp.asarray(grid.delay_steps, jnp.int32),
                              period_steps=jnp.asarray(grid.period_steps, jnp.int32),
                              on_steps=jnp.asarray(grid.on_steps, jnp.int32), torque_limit=full(config.torque_limit_nm)),
        drop_height=jnp.asarray(grid.drop_height_m, jnp.float32),
        options=ModelOptions(one_way=opt("spring_one_way"), knee_damping=opt("knee_damping_nms"),
                             floor_friction=opt("floor_friction"), floor_restitution=opt("floor_restitution"),
                             hip_kp=opt("hip_servo_kp"), hip_kd=full(config.hip_servo_kd_nms),
                             hip_limit=full(config.torque_limit_nm), mass_scale=jnp.asarray(scales["mass_spread"]),
                             damping_scale=jnp.asarray(scales["damping_spread"])),
        noise=loop_noise(config, grid, loop_keys),
        q_spring=jnp.asarray(q_ref * scales["knee_rest_spread"]))


@functools.partial(jax.jit, static_argnames=("spec",))
def simulate_chunk(model: mjx.Model, data0: mjx.Data, params: RunParams, spec: RunSpec) -> RunOutput:
    """A batch of configurations (params leaves of shape (batch,)); the outputs stay on the device."""
    return jax.vmap(rollout, in_axes=(None, None, 0, None))(model, data0, params, spec)


@functools.partial(jax.jit, static_argnames=("spec", "stride"))
def summarize_chunk(out: RunOutput, criteria: Criteria, traj_rows: jax.Array, spec: RunSpec, stride: int):
    """Metrics of a simulated chunk against `criteria` (band_m per row, (chunk,)) and the decimated heights of
    rows `traj_rows` (S,). On the device: no eager operation, so nothing to compile besides this."""
    metrics = jax.vmap(run_metrics, in_axes=(0, Criteria(0, None, None, None), None))(out, criteria, spec)
    return metrics, out.heights[traj_rows][:, stride - 1::stride]



def pick_devices(name: str | None, n_devices: int | None = None) -> list[jax.Device]:
    """Devices of one platform: 'cpu', 'gpu' or None (JAX's default: the GPUs when visible); the first n or all."""
    try:
        devs = jax.devices() if name is None else jax.devices(name)
    except RuntimeError as err:  # e.g. JAX_PLATFORMS=gpu on a machine without one
        raise ConfigError(f"device: no {name or os.environ.get('JAX_PLATFORMS') or 'default'!r} device is visible to "
                          f"JAX ({str(err).splitlines()[0][:120]})") from None
    if n_devices is not None:
        if not 1 <= n_devices <= len(devs):
            raise ConfigError(f"n_devices: {n_devices} is out of range; allowed: 1 .. {len(devs)} ({devs[0].platform})")
        devs = devs[:n_devices]
    return devs


def resolve_backend(name: str | None, device: jax.Device) -> str:
    """'auto' -> the fastest measured for the device (BENCHMARKS.md): MuJoCo C on a CPU, MJX on a GPU."""
    if name in (None, "auto"):
        return "native" if device.platform == "cpu" else "mjx"
    if name not in BACKENDS:
        raise ConfigError(f"backend: {name!r} is not one of {', '.join(BACKENDS)}, auto")
    if name in ("native", "pybullet") and device.platform != "cpu":
        raise ConfigError(f"backend: {name!r} ({simulator_name(name)}) runs on the CPU; use --device cpu or --backend mjx")
    if name == "pybullet":
        require_pybullet()
    return name


def simulator_name(backend: str) -> str:
    """The simulator and its precision, as reports name it: MuJoCo C is float64; MJX runs in JAX's float type."""
    if backend == "native":
        return "MuJoCo C (float64)"
    if backend == "pybullet":
        return f"PyBullet {pybullet_version()} (float64)" if pybullet_available() else "PyBullet (float64)"
    return f"MJX ({'float64' if jax.config.jax_enable_x64 else 'float32'})"


def describe_devices(devices: list[jax.Device]) -> str:
    d = devices[0]
    name = f"cpu ({platform.processor() or platform.machine()}, {os.cpu_count()} cores)" if d.platform == "cpu" \
        else f"{d.platform} ({getattr(d, 'device_kind', '') or ''})"
    return name + (f" x {len(devices)}" if len(devices) > 1 else "")


class Backend(NamedTuple):
    run: object  # (RunParams (chunk,), FlatGrid of the same rows) -> RunOutput
    summarize: object  # (RunOutput, Criteria, traj rows) -> (metrics, trajectories)
    spec: RunSpec
    mj_model: mujoco.MjModel
    pads: bool  # whether `run` needs exactly chunk_size rows (a compiled program) or takes any number


def make_backend(config: SweepConfig, robot: Robot, plan: SweepPlan, backend: str, devices: list[jax.Device], *,
                 record: tuple[str, ...] = (), snapshot_steps: tuple[int, ...] = (), stride: int = TRAJ_STRIDE
                 ) -> Backend:
    """The chosen backend for the plan's chunk size. 'mjx' compiles the simulation and the summary here (timed as
    compile; through the on-disk program cache for one device); with several devices the configuration axis is
    sharded over a 1-D mesh ('batch') and the model is replicated. 'native' runs MuJoCo C."""
    kwargs = dict(record=record, snapshot_steps=snapshot_steps)
    history = plan.history_len
    size = plan.chunks.chunk_size
    traj_shape = jax.ShapeDtypeStruct((MAX_TRAJ_PER_CHUNK,), jnp.int32)
    criteria = Criteria(band_m=jax.ShapeDtypeStruct((size,), jnp.float32),
                        max_settling_s=jax.ShapeDtypeStruct((), jnp.float32),
                        min_final_height_m=jax.ShapeDtypeStruct((), jnp.float32),
                        thresholds={k: jax.ShapeDtypeStruct((), jnp.float32) for k in robot.thresholds})
    if backend == "native":
        sim = prepare(config, robot, history, "cpu", native=True, **kwargs)
        native = NativeBackend(sim.mj_model, sim.qpos0, sim.spec)
        summarize = functools.partial(summarize_chunk, spec=sim.spec, stride=stride)
        return Backend(native, summarize, sim.spec, sim.mj_model, pads=False)
    if backend == "pybullet":
        sim = prepare(config, robot, history, "cpu", **kwargs)
        bullet = PyBulletBackend(sim.mj_model, sim.qpos0, sim.spec)
        summarize = functools.partial(summarize_chunk, spec=sim.spec, stride=stride)
        return Backend(bullet, summarize, sim.spec, sim.mj_model, pads=False)
    sim = prepare(config, robot, history, devices[0].platform, **kwargs)
    mj_data = mujoco.MjData(sim.mj_model)
    mj_data.qpos[:] = sim.qpos0
    mujoco.mj_forward(sim.mj_model, mj_data)
    mesh = jax.sharding.Mesh(np.array(devices), ("batch",))
    batch = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
    replicated = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
    model, data0 = jax.device_put((mjx.put_model(sim.mj_model), mjx.put_data(sim.mj_model, mj_data)), replicated)
    place = lambda params: jax.device_put(params, batch)
    proto = place(run_params(config, plan.row_points(np.arange(size) % plan.chunks.total_rows)))
    summary = functools.partial(summarize_chunk, spec=sim.spec, stride=stride)
    directory = program_cache_dir()
    if directory is not None and len(devices) == 1:  # exported programs on disk (program_cache): reruns skip tracing
        leaves, treedef = jax.tree_util.tree_flatten((model, data0))
        simulate = lambda leaves, p: simulate_chunk(*jax.tree_util.tree_unflatten(treedef, leaves), p, sim.spec)
        where = dict(key_parts=(model_bytes(sim.mj_model), sim.spec, treedef, stride), device=devices[0],
                     directory=directory, pytrees=PYTREES)
        exe = compiled_program(simulate, (leaves, proto), name=f"{robot.name}-rollout", **where)
        summarize = compiled_program(summary, (exe.out_info, criteria, traj_shape), name=f"{robot.name}-summary",
                                     **where)
        return Backend(lambda params, _: exe(leaves, place(params)), summarize, sim.spec, sim.mj_model, pads=True)
    exe = simulate_chunk.lower(model, data0, proto, sim.spec).compile()
    summarize = summarize_chunk.lower(exe.out_info, criteria, traj_shape, sim.spec, stride).compile()
    return Backend(lambda params, _: exe(model, data0, place(params)), summarize, sim.spec, sim.mj_model, pads=True)
