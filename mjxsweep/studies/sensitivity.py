"""How much the leg's verdicts rest on choices the paper does not state: the paper grid rerun under each alternative,
the cells whose verdict changes against the baseline, and whether each of the paper's claims still holds.

The alternatives (`alternatives(config)`):

- the settling band: ±2 % (ours), ±5 %, ±10 % of the λ = 1 reference's drop;
- the time origin of settling: from release (ours), or from touchdown. The leg falls freely and identically in
  every configuration until its foot touches, so "settled within 0.7 s of touchdown" is "settled within
  0.7 s + t_touchdown of release" (link.touchdown);
- what "10 % compression" is measured from: the straight leg (ours, q_d = 20.46°), or the leg's length at
  touchdown (q_d from `calibrate_rest_angle(reading="touchdown")`);
- the motor's torque bound: 2.7 Nm (ours, Solo's), or none;
- the spring: two-way (ours), or one-way (it acts only when the knee flexes beyond q_d; docs/quadruped.md).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from .calibration import calibrate_rest_angle
from ..analysis.claims import leg_claims
from ..core.samples import lowest_from_which_all
from ..core.config import ConfigError, SweepConfig
from ..analysis.link import touchdown
from ..robots import robot_config
from ..engine import run_sweep


@dataclasses.dataclass(frozen=True)
class Alternative:
    name: str
    overrides: dict[str, Any]  # SweepConfig fields, applied to the baseline config


def alternatives(config: SweepConfig, *, calibrate: bool = True) -> list[Alternative]:
    """The baseline and each alternative reading of the paper (module docstring), for `config`'s leg."""
    step, _ = touchdown(config)
    t_td = step * config.timestep_s
    out = [Alternative("baseline (ours)", {})]
    if config.settle_band_m == 0:  # the relative band (an absolute one is the user's own choice)
        out += [Alternative("settling band ±5 %", {"settle_band": 0.05}),
                Alternative("settling band ±10 %", {"settle_band": 0.10})]
    out.append(Alternative(f"settling timed from touchdown (+{t_td * 1e3:.0f} ms)",
                           {"max_settling_s": config.max_settling_s + t_td}))
    if calibrate:
        q_d = calibrate_rest_angle(0.10, config, reading="touchdown")["knee_rest_deg"]
        out.append(Alternative(f"10 % compression of the touchdown length (q_d {q_d:.2f}°)", {"knee_rest_deg": q_d}))
    out += [Alternative("no torque bound", {"torque_limit_nm": 1e4}),
            Alternative("one-way spring", {"spring_one_way": (1.0,)})]
    return out


def _claim_details(viable: np.ndarray, cfg: SweepConfig) -> dict[str, Any]:
    """The claims, and the numbers behind them: the shortest delay from which λ = 0 fails at every duty of the
    highest rate (and every longer delay too), and the smallest λ from which every λ lands at every delay ≤ 60 ms."""
    lam, delay, freq = (np.asarray(getattr(cfg, k), float) for k in ("lam", "delay_ms", "freq_hz"))
    claims = leg_claims(viable, lam, delay, freq)
    li, di = np.argsort(lam), np.argsort(delay)  # the axes need not be given in order
    lam, delay, viable = lam[li], delay[di], viable[li][:, di]
    top = int(np.argmax(freq))
    fails = ~viable[np.argmin(lam), :, top, :].any(axis=-1) if (lam == 0).any() else np.zeros(delay.size, bool)
    early = delay <= 60 + 1e-9
    ok = viable[:, early].reshape(lam.size, -1).all(axis=1) if early.any() else np.zeros(lam.size, bool)
    plain = lambda v: None if np.isnan(v) else float(v)
    out = {**claims, "active_fails_from_ms": plain(lowest_from_which_all(delay, fails)),  # and every longer delay
           "lam_lands_to_60ms": plain(lowest_from_which_all(lam, ok))}
    # a claim whose cells the grid lacks is not judged ("not on this grid"), rather than holding or failing
    if not ((lam <= 1e-9).any() and (delay >= 30 - 1e-9).any()):
        out["active_fails_from_30ms"] = None
    if not ((lam >= 0.7 - 1e-9).any() and (delay >= 60 - 1e-9).any()):
        out["hybrid_lands_to_60ms"] = out["lam_lands_to_60ms"] = None
    return out


def check_sensitivity(config: SweepConfig) -> None:
    """The claims are the single leg's, over λ × delay × rate × duty."""
    if config.robot != "leg" or len(config.grid_shape) != 4:
        raise ConfigError("sensitivity: the single leg's claims need the leg over λ × delay × rate × duty only")


def run_sensitivity(config: SweepConfig, alts: list[Alternative] | None = None, *, device=None, backend="auto",
                    progress=True) -> dict[str, Any]:
    """Each alternative's sweep of `config`'s grid; per alternative the changed cells and the claims."""
    check_sensitivity(config)
    alts = alternatives(config) if alts is None else alts
    rows, base = [], None
    for alt in alts:
        cfg = robot_config({**config.to_dict(), **alt.overrides}, "leg")
        res = run_sweep(cfg, device=device, backend=backend, progress=progress)
        viable = np.asarray(res.metrics["viable"], bool).reshape(cfg.grid_shape)
        base = viable if base is None else base
        changed = viable != base
        rows.append({"name": alt.name, "overrides": alt.overrides, "viable_share": float(viable.mean()),
                     "changed": int(changed.sum()), "now_viable": int((changed & viable).sum()),
                     "now_failed": int((changed & ~viable).sum()), **_claim_details(viable, cfg),
                     "run_s": res.timings.get("run_s", 0.0), "viable": viable})
    return {"config": config, "rows": rows, "device": res.device, "backend": res.backend}


def format_table(result: dict[str, Any]) -> str:
    """Markdown: per alternative, changed cells and the claims (docs/results.md's table)."""
    n = result["rows"][0]["viable"].size
    lines = ["| reading | viable | cells changed (now viable / now failed) | λ = 0 fails at 1 kHz from | "
             "claim 1: λ = 0 fails from 30 ms | smallest λ landing to 60 ms | claim 2: λ ≥ 0.7 lands to 60 ms |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    fmt = lambda v, unit="": "never" if v is None else f"{v:g}{unit}"
    claim = lambda v: "not on this grid" if v is None else "holds" if v else "fails"
    for r in result["rows"]:
        lines.append(f"| {r['name']} | {r['viable_share']:.1%} | {r['changed']} of {n} ({r['now_viable']} / "
                     f"{r['now_failed']}) | {fmt(r['active_fails_from_ms'], ' ms')} | "
                     f"{claim(r['active_fails_from_30ms'])} | "
                     f"{'not on this grid' if r['hybrid_lands_to_60ms'] is None else fmt(r['lam_lands_to_60ms'])} | "
                     f"{claim(r['hybrid_lands_to_60ms'])} |")
    return "\n".join(lines)


def json_summary(result: dict[str, Any]) -> dict[str, Any]:
    """The result as plain JSON data: config, device, backend and the rows (without the viable maps)."""
    rows = [{k: v for k, v in r.items() if k != "viable"} for r in result["rows"]]
    return {"config": result["config"].to_dict(), "device": result["device"], "backend": result["backend"],
            "rows": rows}
