"""The command line: theory numbers, a small scene run, and clear errors for bad input."""

import numpy as np
import pytest

from warpvdw.cli import main
from warpvdw.eos import coexistence, spinodal
from warpvdw.schema import open_dataset


def test_theory_prints_coexistence_and_spinodal(capsys):
    assert main(["theory", "--temperature", "0.8"]) == 0
    out = capsys.readouterr().out
    c = coexistence(0.8)
    lo, hi = spinodal(0.8)
    for value in (c.rho_gas, c.rho_liquid, lo, hi):
        assert f"{value:.6f}"[:7] in out


def test_bad_device_is_an_error_naming_the_flag(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["scene", "quench", "--device", "gpu7"])
    assert exc.value.code == 2
    assert "device" in capsys.readouterr().err


@pytest.mark.parametrize("setting,field", [("temperature=-0.5", "temperature"),
                                           ("mean_density=2.2", "mean_density"),
                                           ("n_particles=30", "box"),
                                           ("viscosity=1", "unknown scene parameter")])
def test_bad_scene_parameters_are_errors_and_write_nothing(tmp_path, capsys, setting, field):
    out = tmp_path / "out"
    assert main(["scene", "quench", "--set", setting, "--out", str(out), "--device", "cpu",
                 "--quiet"]) == 2
    err = capsys.readouterr().err
    assert field in err
    assert not out.exists()


def test_scene_run_writes_a_dataset(tmp_path):
    out = tmp_path / "q"
    code = main(["scene", "quench", "--set", "n_particles=120", "--set", "aspect_ratio=1.0",
                 "--set", "steps=20", "--set", "sample_every=10", "--set", "equilibration_steps=5",
                 "--replicas", "2", "--out", str(out), "--device", "cpu", "--quiet"])
    assert code == 0
    ds = open_dataset(out / "quench.nc")       # the CF file decoded (tests/test_cf.py)
    assert ds.sizes["replica"] == 2 and ds.sizes["time"] == 3
    assert set(np.unique(ds.status.values)) <= {"ok", "not_separated", "unstable"}
    assert ds.attrs["device"].startswith("cpu") and ds.attrs["warp_version"]
    assert ds.temperature.attrs["units"] and ds.density_histogram.attrs["long_name"]


def test_examples_lists_prints_and_copies_without_overwriting(tmp_path, capsys):
    from pathlib import Path

    assert main(["examples"]) == 0
    listing = capsys.readouterr().out
    assert "quick" in listing and "phase_diagram" in listing
    assert main(["examples", "quick"]) == 0
    repo_quick = Path(__file__).resolve().parents[1] / "sweeps" / "quick.yaml"
    assert capsys.readouterr().out == repo_quick.read_text()
    mine = tmp_path / "quench.yaml"
    mine.write_text("# my edits\n")
    assert main(["examples", "--to", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "1 already there" in out and mine.read_text() == "# my edits\n"
    assert (tmp_path / "quick.yaml").read_text() == repo_quick.read_text()
    assert main(["examples", "nope"]) == 2
    assert "allowed: critical_point, gradient_M, phase_diagram, quench, quick" in capsys.readouterr().err


def test_log_levels_v_and_q(tmp_path, capsys):
    """-v logs each batch as it ends; -q keeps warnings off stderr; the default shows them."""
    import warnings

    from conftest import TINY_SWEEP

    sweep = tmp_path / "tiny.yaml"
    sweep.write_text(TINY_SWEEP)     # its averaging window is short: run warns about it
    with warnings.catch_warnings():
        warnings.simplefilter("always")     # not once per session: every run warns
        assert main(["-v", "run", str(sweep), "--out", str(tmp_path / "a"), "--quiet",
                     "--workers", "1"]) == 0
        err = capsys.readouterr().err
        assert err.count("finished") == 4 and "batch " in err            # 4 batches
        assert "warning: " in err and "\n\n" not in err
        assert main(["-q", "run", str(sweep), "--out", str(tmp_path / "b"), "--quiet",
                     "--workers", "1"]) == 0
        err = capsys.readouterr().err
    assert "warning" not in err and "finished" not in err


def test_every_option_has_help_text():
    """`warpvdw CMD --help` explains every argument of every command (issue 14)."""
    import argparse

    from warpvdw.cli import FORWARDED, build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    missing = [f"{name} {action.dest}" for name, parser in sub.choices.items()
               if name not in FORWARDED for action in parser._actions
               if not action.help and not isinstance(action, argparse._HelpAction)]
    assert not missing
    scene = sub.choices["scene"].format_help()
    assert "quench, slab, droplet, bubble" in scene and "conductivity" in scene


def test_bench_times_every_neighbour_mode_in_2d_and_3d(tmp_path, capsys):
    """`warpvdw bench` rows for each mode asked for (their neighbour counts agree: the same
    state), in 2D and 3D; zplanes in 3D is refused naming the flag."""
    import json

    out = tmp_path / "bench.jsonl"
    assert main(["bench", "--device", "cpu", "--shapes", "1x300", "--effects", "cohesion",
                 "--neighbour-modes", "zplanes", "cells", "--steps", "1", "--warmup", "1",
                 "--out", str(out)]) == 0
    assert main(["bench", "--device", "cpu", "--dim", "3", "--shapes", "1x800",
                 "--effects", "cohesion", "--neighbour-modes", "groups", "cells", "--steps", "1",
                 "--warmup", "1", "--mean-densities", "0.15", "--out", str(out)]) == 0
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert [r["neighbour_mode"] for r in rows] == ["zplanes", "cells", "groups", "cells"]
    assert rows[0]["neighbours_H"] == rows[1]["neighbours_H"] > 30
    assert rows[2]["neighbours_H"] == rows[3]["neighbours_H"] > 30
    assert all(r["seconds_per_step"] > 0 for r in rows)
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["bench", "--device", "cpu", "--dim", "3", "--neighbour-modes", "zplanes"])
    assert exc.value.code == 2
    assert "--neighbour-modes: got zplanes with --dim 3" in capsys.readouterr().err


def test_a_closed_pipe_is_quiet(tmp_path):
    """`warpvdw ... | head` that closes the pipe early: exit 141 like cat, no traceback."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "warpvdw", "examples", "phase_diagram"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # before the child writes: its first write meets a closed pipe
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141, err
    assert err == ""
