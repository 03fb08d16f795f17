"""Every flag and positional of every subcommand, read from the parser itself, against hostile values (NaN, inf,
0, negative, huge, empty, a word, a directory, a binary file, a missing folder, a results file with a flipped byte). Each run ends in exit 0, or in
exit 2 with one line; none prints a traceback or changes a file that existed before it. A new flag or subcommand
is covered without editing this file; a new positional needs a valid value in POSITIONAL (the test says so).

Subcommands with --dry-run run with it (they validate everything and simulate nothing); the others are cheap on
the tiny inputs given here. The default tier draws one hostile value per flag (rotating, so that every value
meets every subcommand); `-m slow` runs all of them.
"""

from __future__ import annotations

import argparse
import hashlib
import shutil

import pytest

from mjxsweep.cli.commands import build_parser, main

HOSTILE = ("nan", "inf", "-inf", "0", "-1", "1e300", "99999999999999999999", "", "x", "{dir}", "{binary}",
           "{missing}/x.h5", "{flipped}")
POSITIONAL = {"file": ["{good}"], "measured": ["{csv}"], "shards": ["{shard0}", "{shard1}"]}  # valid values
EXTRA = {"scaling": ["--sweep"]}  # flags without which most of a subcommand's flags are refused outright
TINY = ["--lam", "0.5,1", "--delay-ms", "0", "--freq-hz", "1000", "--duty", "1", "--duration", "0.3"]


def _subcommands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _cases(every: bool) -> list[tuple[str, list[str]]]:
    """(id, argv) for each flag and positional of each subcommand and each hostile value (or two of them)."""
    out = []
    for name, p in _subcommands().items():
        positionals = [a for a in p._actions if not a.option_strings]
        missing = [a.dest for a in positionals if a.dest not in POSITIONAL]
        assert not missing, f"{name}: give a valid value for the positional {missing} in POSITIONAL"
        base = [name] + [v for a in positionals for v in POSITIONAL[a.dest]] + EXTRA.get(name, [])
        dry = ["--dry-run"] if any("--dry-run" in a.option_strings for a in p._actions) else []
        options = [a for a in p._actions if a.option_strings and not isinstance(a, argparse._HelpAction)]
        for j, a in enumerate(positionals + options):
            if a.option_strings and a.nargs == 0:  # a switch: alone, beside the valid base
                out.append((f"{name} {a.option_strings[-1]}", base + [a.option_strings[-1]] + dry))
                continue
            picks = range(len(HOSTILE)) if every else ((j + len(name)) % len(HOSTILE),)
            for i in dict.fromkeys(picks):
                v = HOSTILE[i]
                if a.option_strings:
                    argv = base + [a.option_strings[-1], v] + dry
                else:  # the positional itself is hostile
                    k = base.index(POSITIONAL[a.dest][0])
                    argv = base[:k] + [v] + base[k + len(POSITIONAL[a.dest]):] + dry
                out.append((f"{name} {a.option_strings[-1] if a.option_strings else a.dest}={v!r}", argv))
    return out


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Valid inputs for the positionals and files that must survive every run: {name: path}."""
    tmp = tmp_path_factory.mktemp("fuzz")
    files = {"good": tmp / "good.h5", "shard0": tmp / "s0.h5", "shard1": tmp / "s1.h5"}
    assert main(["sweep", "--out", str(files["good"]), *TINY, "--no-plots", "--quiet"]) == 0
    for i in (0, 1):
        assert main(["sweep", "--out", str(files[f"shard{i}"]), *TINY, "--shard", f"{i}/2", "--quiet"]) == 0
    files["csv"] = tmp / "drop.csv"
    rows = "\n".join(f"{0.001 * i:.3f},{0.425 - 0.00005 * i:.6f}" for i in range(300))
    files["csv"].write_text("# lam = 1\n# freq_hz = 1000\n# delay_ms = 0\n# duty = 1\ntime_s,hip_height_m\n" + rows
                            + "\n")
    files["binary"] = tmp / "binary.h5"
    files["binary"].write_bytes(bytes(range(256)) * 8)
    data = bytearray(files["good"].read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte in a results file
    files["flipped"] = tmp / "flipped.h5"
    files["flipped"].write_bytes(bytes(data))
    files["dir"] = tmp / "a_folder"
    files["dir"].mkdir()
    (files["dir"] / "keep.txt").write_text("an earlier output\n")
    files["missing"] = tmp / "no" / "such" / "folder"
    return files


def _digests(files) -> dict[str, str]:
    return {str(p): hashlib.sha256(p.read_bytes()).hexdigest() for f in files.values() if f.exists()
            for p in ([f] if f.is_file() else f.rglob("*")) if p.is_file()}


def _run(argv, inputs, tmp_path, monkeypatch, capsys):
    argv = [a.format(**{k: str(v) for k, v in inputs.items()}) for a in argv]
    before = _digests(inputs)
    monkeypatch.chdir(tmp_path)  # default outputs go to a fresh folder
    try:
        rc = main(argv)
    except SystemExit as stop:  # argparse: --help, a usage error
        rc = stop.code
    err = capsys.readouterr().err
    assert rc in (0, 2), (argv, rc, err)
    assert "Traceback" not in err, (argv, err)
    if rc == 2:
        lines = [x for x in err.splitlines() if not x.startswith("warning: ")]
        assert len(lines) == 1 and lines[0].startswith("mjxsweep: error: "), (argv, err)
    after = _digests(inputs)
    assert {p: after.get(p) for p in before} == before, f"{argv} changed or removed an input or an earlier output"
    if "--dry-run" in argv:
        assert not inputs["missing"].parent.parent.exists(), f"{argv} made a folder in a dry run"
        assert not list(tmp_path.iterdir()), f"{argv} wrote {list(tmp_path.iterdir())} in a dry run"
    shutil.rmtree(inputs["missing"].parent.parent, ignore_errors=True)  # an output folder a run may make


FEW = _cases(every=False)
ALL = [c for c in _cases(every=True) if c not in FEW]


@pytest.mark.parametrize("argv", [c[1] for c in FEW], ids=[c[0] for c in FEW])
def test_hostile_value_exits_0_or_2_with_one_line(argv, inputs, tmp_path, monkeypatch, capsys):
    _run(argv, inputs, tmp_path, monkeypatch, capsys)


@pytest.mark.slow
@pytest.mark.parametrize("argv", [c[1] for c in ALL], ids=[c[0] for c in ALL])
def test_every_hostile_value_exits_0_or_2_with_one_line(argv, inputs, tmp_path, monkeypatch, capsys):
    _run(argv, inputs, tmp_path, monkeypatch, capsys)


def test_every_subcommand_that_simulates_has_a_dry_run():
    """The fuzz runs a subcommand's accepted inputs to the end unless it has --dry-run; those without one must stay
    cheap on the tiny inputs (they read, draw, or simulate a few drops; they do not sweep)."""
    cheap = {"merge", "plot", "calibrate", "compare"}
    for name, p in _subcommands().items():
        if name not in cheap:
            assert any("--dry-run" in a.option_strings for a in p._actions), f"{name} has no --dry-run"
