"""Sweep-file validation (warpvdw.config): schema, ranges, every problem reported at once."""

import textwrap
import warnings
from pathlib import Path

import pytest

from warpvdw.problems import ConfigError
from warpvdw.sweep.plan import describe_sweep
from warpvdw.sweep.config import SweepWarning, load_sweep, parse_sweep, validate_scene_parameters
from warpvdw.scenes.coexistence import window_size
from warpvdw.scenes.parameters import SceneParameters
from warpvdw.scenes.geometry import bulk_geometry_problems, resolve_geometry
from warpvdw.timeseries import MIN_WINDOW_SAMPLES
from conftest import TINY_SWEEP

REPO = Path(__file__).resolve().parents[1]

# listed out of order on purpose: the parser sorts the grid
GOOD = TINY_SWEEP.replace("temperatures: [0.7, 0.9]", "temperatures: [0.9, 0.7]")


def parse(text):
    return parse_sweep(textwrap.dedent(text), source="test.yaml")


def problems(text):
    with pytest.raises(ConfigError) as info:
        parse(text)
    return info.value.problems, str(info.value)


def test_good_file():
    cfg = parse(GOOD)
    assert cfg.scene == "quench"
    assert cfg.temperatures == (0.7, 0.9)  # sorted
    assert cfg.Ms == (0.0, 1.0)
    assert cfg.replicas == 3 and cfg.n_points == 12
    p = cfg.params
    assert isinstance(p, SceneParameters)
    assert (p.n_particles, p.steps, p.sample_every, p.equilibration_steps) == (64, 20, 10, 10)
    assert p.eta == SceneParameters.eta  # default kept
    assert cfg.device == "cpu" and cfg.batch_size == 4
    assert describe_sweep(cfg) == ("quench, 2 temperatures x 2 M x 3 replicas = 12 points in 4 batches "
                              "(<= 4 replicas a batch)")
    # the hash is of the content, not the text: comments do not matter, steps do
    assert parse(GOOD + "# a comment\n").sweep_hash == cfg.sweep_hash
    assert parse(GOOD.replace("steps: 20", "steps: 30")).sweep_hash != cfg.sweep_hash
    assert parse(GOOD.replace("batch_size: 4", "batch_size: 8")).sweep_hash == cfg.sweep_hash
    # the cell order is how a run executes, not what it computes: a sweep stays resumable
    unsorted = parse(GOOD.replace("  name: quench\n", "  name: quench\n  cell_order_every: 0\n"))
    assert unsorted.params.cell_order_every == 0 != cfg.params.cell_order_every
    assert unsorted.sweep_hash == cfg.sweep_hash
    cells = parse(GOOD.replace("  name: quench\n", "  name: quench\n  neighbour_mode: cells\n"))
    assert cells.params.neighbour_mode == "cells" != cfg.params.neighbour_mode
    assert cells.sweep_hash == cfg.sweep_hash
    pooled = parse(GOOD.replace("  name: quench\n", "  name: quench\n  analysis_workers: 4\n"))
    assert pooled.params.analysis_workers == 4 != cfg.params.analysis_workers
    assert pooled.sweep_hash == cfg.sweep_hash
    assert parse(GOOD.replace("  name: quench\n", "  name: quench\n  eta: 0.2\n")).sweep_hash \
        != cfg.sweep_hash


def test_ranges_and_scalars():
    cfg = parse(GOOD.replace("temperatures: [0.9, 0.7]", "temperatures: {start: 0.5, stop: 1.1, num: 4}")
                .replace("M: [0.0, 1.0]", "M: {start: 0, stop: 1, step: 0.25}"))
    assert cfg.temperatures == (0.5, 0.7, 0.9, 1.1)
    assert cfg.Ms == (0.0, 0.25, 0.5, 0.75, 1.0)
    cfg = parse(GOOD.replace("M: [0.0, 1.0]", "M: 2").replace("temperatures: [0.9, 0.7]",
                                                               "temperatures: 1.3"))
    assert cfg.Ms == (2.0,) and cfg.temperatures == (1.3,)  # supercritical is legal
    # 1e-3 is a float (YAML 1.1 alone would read a string)
    assert parse(GOOD + "dt: 1e-3\n").params.dt == pytest.approx(1e-3)
    # a bare scene name means its default parameters
    cfg = parse("scene: droplet\ntemperatures: 0.8\nM: 1\nreplicas: 1\n")
    assert cfg.scene == "droplet" and SceneParameters.n_particles == "auto"
    # ... and n_particles: auto is sized once for the grid, large enough for bulk phases
    auto = resolve_geometry("droplet", SceneParameters(), [0.8], [1.0])
    assert cfg.params.n_particles == auto.n_particles > 1000 and cfg.params.box == auto.box
    assert bulk_geometry_problems("droplet", cfg.params, [0.8], [1.0]) == []


def test_every_problem_reported_at_once():
    bad = """
    scene:
      name: quench
      n_particle: 64            # typo
      mean_density: 2.5         # rho b >= 1
      h: 2.5
      H: 2.0                    # H < h
      eta: "lots"               # wrong type
      steps: 10                 # belongs at the top level
    temperatures: [0.7, 0.8, -0.5]
    M: [1.0, -1.0]
    replicas: 0
    steps: 0
    sample_every: 50
    dt: 0.0
    integrator: euler
    device: gpu
    batch_size: 0
    colour: blue
    """
    probs, text = problems(bad)
    expected = {
        "scene.n_particle": "did you mean 'n_particles'",
        "scene.mean_density": "rho b < 1",
        "scene.H": "H >= h",
        "scene.eta": "'lots'",
        "scene.steps": "top level",
        "temperatures[2]": "-0.5",
        "M[1]": "-1.0",
        "replicas": ">= 1",
        "steps": ">= 1",
        "dt": "> 0",
        "integrator": "'verlet' or 'rk4'",
        "device": "'gpu'",
        "batch_size": "0",
        "colour": "unknown key",
    }
    for key, fragment in expected.items():
        lines = [p for p in probs if p.startswith(key + ":")]
        assert lines, f"no problem named {key!r} in:\n{text}"
        assert any(fragment in p for p in lines), (key, lines)
        assert all("allowed" in p or "did you mean" in p or "top level" in p for p in lines)
    assert text.startswith(f"test.yaml: {len(probs)} problems")
    assert len(probs) >= len(expected)


def test_sample_every_and_box_checks():
    probs, _ = problems(GOOD.replace("sample_every: 10", "sample_every: 50"))
    assert any(p.startswith("sample_every: got 50") and "<= steps = 20" in p for p in probs)
    # 40 particles at density 0.6: box 8.2 x 8.2 < 2H = 10
    probs, _ = problems(GOOD.replace("n_particles: 64", "n_particles: 40"))
    assert len(probs) == 1 and probs[0].startswith("scene.n_particles: got 40 (box 8.165 x 8.165)")
    assert "2H = 10" in probs[0] and "n_particles >= 60" in probs[0]
    # an explicit box is checked too, and must have dim lengths
    probs, _ = problems(GOOD.replace("aspect_ratio: 1.0", "box: [30, 8]"))
    assert probs[0].startswith("scene.box: got [30, 8]") and ">= 2H = 10" in probs[0]
    probs, _ = problems(GOOD.replace("aspect_ratio: 1.0", "box: [30, 30, 30]"))
    assert any(p.startswith("scene.box") and "2 lengths" in p for p in probs)


def test_axis_problems():
    probs, _ = problems(GOOD.replace("temperatures: [0.9, 0.7]",
                                     "temperatures: {start: 0.5, stop: 1.0, num: 3, step: 0.1}"))
    assert probs[0].startswith("temperatures: got") and "exactly one of" in probs[0]
    probs, _ = problems(GOOD.replace("temperatures: [0.9, 0.7]",
                                     "temperatures: {start: 0.0, stop: 1.0, step: -0.1}"))
    assert any(p.startswith("temperatures.start: got 0.0") for p in probs)
    assert any(p.startswith("temperatures.step: got -0.1") for p in probs)
    probs, _ = problems(GOOD.replace("temperatures: [0.9, 0.7]", "temperatures: [0.7, 0.7]"))
    assert probs[0].startswith("temperatures[1]: got 0.7 (same as temperatures[0])")
    probs, _ = problems(GOOD.replace("temperatures: [0.9, 0.7]", "temperatures: []"))
    assert probs[0].startswith("temperatures: got []")
    probs, _ = problems(GOOD.replace("temperatures: [0.9, 0.7]", "temperatures: [0.7, hot]"))
    assert probs[0].startswith("temperatures[1]: got 'hot'")
    probs, _ = problems(GOOD.replace("temperatures: [0.9, 0.7]", "temperatures: warm"))
    assert probs[0].startswith("temperatures: got 'warm'; allowed: a number, a list")
    probs, _ = problems(GOOD.replace("M: [0.0, 1.0]", "M: {start: 0, stop: 1, num: 3, colour: 2}"))
    assert probs[0].startswith("M.colour: unknown key")


def test_structure_problems():
    probs, _ = problems("scene: {name: quench}\n")
    assert {p.split(":")[0] for p in probs} >= {"temperatures", "M", "replicas"}
    assert all("missing" in p for p in probs)
    probs, _ = problems("- 1\n- 2\n")
    assert "a mapping" in probs[0]
    probs, _ = problems("scene: [unclosed\n")
    assert probs[0].startswith("YAML syntax") and "line" in probs[0]
    probs, _ = problems(GOOD + "replicas: 4\n")
    assert any(p.startswith("replicas: given twice") for p in probs)
    probs, _ = problems(GOOD.replace("name: quench", "name: puddle"))
    assert probs[0].startswith("scene.name: got 'puddle'") and "'quench'" in probs[0]
    probs, _ = problems(GOOD.replace("replicas: 3", "replicas: 3.5"))
    assert probs[0].startswith("replicas: got 3.5; allowed: a valid integer")
    probs, _ = problems(GOOD + "cluster: {scheduler: 'tcp://x:1', n_workers: 2}\n")
    assert probs[0].startswith("cluster.n_workers: got 2")
    probs, _ = problems(GOOD.replace("  aspect_ratio: 1.0", "  aspect_ratio: 1.0\n  temperature: 0.5\n"
                                     "  effects: {capilary: true}"))
    assert any(p.startswith("scene.temperature:") and "'temperatures'" in p for p in probs)
    assert any(p.startswith("scene.effects.capilary: unknown effect (did you mean 'capillary'?)")
               for p in probs)


def test_warnings_not_errors():
    slab = GOOD.replace("name: quench", "name: slab").replace("[0.9, 0.7]", "[0.9, 1.2]") \
        .replace("  n_particles: 64\n", "")
    with pytest.warns(SweepWarning, match="T_c"):
        cfg = parse(slab)
    assert cfg.temperatures == (0.9, 1.2)
    with pytest.warns(SweepWarning, match="conduct"):
        parse(GOOD.replace("aspect_ratio: 1.0", "aspect_ratio: 1.0\n  conductivity: 0.0"))
    # an averaging window too short for the verdicts is legal, but said
    with pytest.warns(SweepWarning, match="averaging window .* holds 2 samples"):
        parse(GOOD)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parse(GOOD.replace("sample_every: 10", "sample_every: 1"))


def test_two_phase_scene_too_small_for_bulk_is_refused_with_the_size_needed():
    slab = GOOD.replace("name: quench", "name: slab").replace("n_particles: 64", "n_particles: 400") \
        .replace("aspect_ratio: 1.0", "aspect_ratio: 2.0")
    probs, text = problems(slab)
    assert len(probs) == 1 and probs[0].startswith("scene.n_particles: got 400")
    # the hottest temperature below T_c sets the size; the message says what is enough
    assert "T = 0.9" in probs[0] and "n_particles: auto (here " in probs[0]
    need = resolve_geometry("slab", SceneParameters(aspect_ratio=2.0), [0.7, 0.9], [0.0, 1.0])
    assert f"here {need.n_particles}," in probs[0]
    assert parse(slab.replace("n_particles: 400", f"n_particles: {need.n_particles}")
                 .replace("sample_every: 10", "sample_every: 1")).params.n_particles == need.n_particles


def test_validate_scene_parameters():
    p = validate_scene_parameters({"n_particles": 200, "temperature": 0.7, "M": 0, "dt": 0.01})
    assert (p.n_particles, p.temperature, p.M, p.dt) == (200, 0.7, 0.0, 0.01)
    with pytest.raises(ConfigError) as info:
        validate_scene_parameters({"temperature": -1.0, "H": 1.0, "integrator": "euler", "nope": 1,
                                   "cell_order_every": -5, "neighbour_mode": "octree"})
    text = str(info.value)
    for key in ("temperature: got -1.0", "H: got 1.0", "integrator: got 'euler'", "nope: unknown key",
                "cell_order_every: got -5",
                "neighbour_mode: got 'octree'; allowed: 'auto' or 'groups' or 'zplanes' or 'cells'"):
        assert key in text, text
    assert isinstance(info.value, ValueError)  # what `warpvdw scene` catches


@pytest.mark.parametrize("name", ["quick.yaml", "phase_diagram.yaml", "quench.yaml",
                                  "gradient_M.yaml", "critical_point.yaml"])
def test_shipped_sweeps_validate(name):
    cfg = load_sweep(REPO / "sweeps" / name)
    assert cfg.text.startswith("#")
    if name == "quick.yaml":  # a minute on one core, and every point can be judged
        assert cfg.scene == "slab" and cfg.n_points <= 8 and cfg.params.n_particles <= 500
        assert bulk_geometry_problems(cfg.scene, cfg.params, cfg.temperatures, cfg.Ms) == []
        assert window_size(cfg.params) >= MIN_WINDOW_SAMPLES
    if name == "gradient_M.yaml":
        assert cfg.scene == "slab" and cfg.temperatures == (0.8,) and cfg.Ms == (1.0, 8.0, 21.0)
    if name == "phase_diagram.yaml":
        assert cfg.scene == "slab" and len(cfg.temperatures) >= 10 and len(cfg.Ms) >= 2
        assert min(cfg.temperatures) == 0.5 and max(cfg.temperatures) == 1.1
        assert cfg.params.conductivity == 5.0 and cfg.params.conduction_scheme == "sts"
        assert bulk_geometry_problems(cfg.scene, cfg.params, cfg.temperatures, cfg.Ms) == []
        assert window_size(cfg.params) >= MIN_WINDOW_SAMPLES
    if name == "quench.yaml":
        assert cfg.scene == "quench" and cfg.params.n_particles <= 500
    if name == "critical_point.yaml":  # the corrected critical fit needs five temperatures
        assert cfg.scene == "slab" and len(cfg.temperatures) >= 5 and cfg.replicas >= 2
        assert cfg.params.conductivity == 5.0 and cfg.params.conduction_scheme == "sts"
        assert bulk_geometry_problems(cfg.scene, cfg.params, cfg.temperatures, cfg.Ms) == []
        assert window_size(cfg.params) >= MIN_WINDOW_SAMPLES


def test_cli_validate(tmp_path, capsys):
    from warpvdw.cli import main

    good = tmp_path / "good.yaml"
    good.write_text(GOOD)
    assert main(["validate", str(good)]) == 0
    assert "ok (quench, 2 temperatures" in capsys.readouterr().out
    bad = tmp_path / "bad.yaml"
    bad.write_text(GOOD.replace("replicas: 3", "replicas: 0").replace("dt: 0.05", "") + "dt: -1\n")
    assert main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "replicas: got 0" in err and "dt: got -1" in err
    assert main(["validate", str(tmp_path / "missing.yaml")]) == 2
    assert "cannot read" in capsys.readouterr().err


@pytest.mark.parametrize("path", sorted((REPO / "benchmarks").glob("*/*.yaml")),
                         ids=lambda p: f"{p.parent.name}/{p.name}")
def test_benchmark_sweeps_validate(path):
    """The sweep files the benchmarks and the GPU runs read load, can be judged, and give
    every temperature a box with a bulk plateau."""
    cfg = load_sweep(path)
    assert cfg.text.startswith("#")
    assert window_size(cfg.params) >= MIN_WINDOW_SAMPLES
    if cfg.scene == "slab":
        assert bulk_geometry_problems(cfg.scene, cfg.params, cfg.temperatures, cfg.Ms) == []


def test_validate_counts_the_batches_run_cuts_on_a_cpu(monkeypatch, capsys):
    """`warpvdw validate` tells the tiling `warpvdw run` uses by default, one worker a core:
    ten points on two workers are two batches of five, on one worker one batch."""
    import warpvdw.engine.device
    from warpvdw.cli import main

    monkeypatch.setattr(warpvdw.engine.device, "usable_cores", lambda: 2)
    assert main(["validate", str(REPO / "sweeps" / "critical_point.yaml")]) == 0
    assert "in 2 batches (<= 5 replicas a batch" in capsys.readouterr().out
    cfg = load_sweep(REPO / "sweeps" / "critical_point.yaml")
    assert cfg.batch_size is None and cfg.n_points == 10
    two = describe_sweep(cfg, device="cpu", n_workers=2)
    assert two.endswith("in 2 batches (<= 5 replicas a batch, default for cpu with 2 worker "
                        "processes)"), two
    assert describe_sweep(cfg, device="cpu").endswith("in 1 batch (<= 64 replicas a batch, "
                                                      "default for cpu)")
