"""Pictures: the Warp density field is the smooth-particle sum, and the picture writers work."""

import numpy as np
import pytest
from conftest import assert_readable_figure
from PIL import Image

from warpvdw.scenes.render import (
    FrameRecorder,
    combined_frame,
    density_image,
    histogram_on_phase_diagram,
    make_animation,
    pixel_centres,
    pixel_grid,
    render_batch_density,
    render_density_field,
    render_scene_outputs,
)

H = 2.5


def lucy_2d(r, h):
    q = r / h
    return np.where(q < 1.0, 5.0 / (np.pi * h * h) * (1 + 3 * q) * (1 - q) ** 3, 0.0)


def numpy_field(x, m, box, h, xs, ys, periodic=True):
    """rho at the pixel centres (xs, ys), plain float64 NumPy."""
    P = np.stack(np.meshgrid(xs, ys, indexing="xy"), axis=-1)  # (ny, nx, 2)
    d = P[:, :, None, :] - x[None, None]
    if periodic:
        d -= box * np.round(d / box)
    return (lucy_2d(np.linalg.norm(d, axis=-1), h) * m).sum(-1)


BOX = np.array([12.0, 9.0])
# near the faces and corners, so that the periodic images matter
EDGE_PARTICLES = np.array([[0.3, 0.2], [11.8, 8.9], [6.0, 0.1], [0.1, 4.5], [7.3, 5.1],
                           [11.95, 0.05], [5.0, 8.95]])
EDGE_MASSES = np.array([1.0, 1.5, 0.7, 2.0, 1.2, 0.9, 1.1])


def test_pixel_grid_and_centres():
    assert pixel_grid((40.0, 10.0), 64) == (64, 16)
    assert pixel_grid((10.0, 40.0), 64) == (16, 64)
    assert pixel_grid((12.0, 9.0), (30, 7)) == (30, 7)
    xs, ys = pixel_centres((12.0, 9.0), (4, 3))
    np.testing.assert_allclose(xs, [1.5, 4.5, 7.5, 10.5])
    np.testing.assert_allclose(ys, [1.5, 4.5, 7.5])


@pytest.mark.parametrize("precision,rtol", [("float32", 2e-6), ("float64", 1e-12)])
def test_field_matches_smooth_particle_sum(precision, rtol):
    res = (48, 36)
    field = render_density_field(EDGE_PARTICLES, EDGE_MASSES, None, BOX, H, res, device="cpu",
                                 precision=precision)
    assert field.shape == (36, 48)
    xs, ys = pixel_centres(BOX, res)
    ref = numpy_field(EDGE_PARTICLES, EDGE_MASSES, BOX, H, xs, ys)
    scale = ref.max()
    np.testing.assert_allclose(field, ref, rtol=0, atol=rtol * scale * 10)
    # the corners see the particles of the opposite corners only through the periodic image
    open_sum = numpy_field(EDGE_PARTICLES, EDGE_MASSES, BOX, H, xs, ys, periodic=False)
    for j, i in [(0, 0), (0, -1), (-1, 0), (-1, -1)]:
        assert abs(open_sum[j, i] - ref[j, i]) > 0.05 * scale
        assert field[j, i] == pytest.approx(ref[j, i], rel=rtol * 10, abs=rtol * scale * 10)


def test_batched_replicas_are_kept_apart_and_masses_broadcast():
    rng = np.random.default_rng(3)
    x = rng.random((3, 25, 2)) * BOX
    m = rng.uniform(0.5, 2.0, (3, 25))
    res = (24, 18)
    field = render_density_field(x, m, None, BOX, H, res)
    assert field.shape == (3, 18, 24)
    xs, ys = pixel_centres(BOX, res)
    for r in range(3):
        ref = numpy_field(x[r], m[r], BOX, H, xs, ys)
        np.testing.assert_allclose(field[r], ref, rtol=0, atol=2e-5 * ref.max())
    # a scalar mass, and positions outside the box (wrapped here)
    one = render_density_field(x[0] + BOX * np.array([1, -2]), 1.3, None, BOX, H, res)
    np.testing.assert_allclose(one, numpy_field(x[0], 1.3, BOX, H, xs, ys), rtol=0,
                               atol=2e-5 * one.max())


def test_interpolant_and_per_particle_smoothing_length():
    rng = np.random.default_rng(4)
    x = rng.random((30, 2)) * BOX
    m = rng.uniform(0.5, 2.0, 30)
    rho = rng.uniform(0.2, 1.5, 30)
    a = rng.normal(size=30)
    hs = rng.uniform(1.5, 3.0, 30)
    res = (24, 18)
    xs, ys = pixel_centres(BOX, res)
    got = render_density_field(x, m, rho, BOX, H, res, values=a, precision="float64")
    np.testing.assert_allclose(got, numpy_field(x, m * a / rho, BOX, H, xs, ys), atol=1e-12)
    got = render_density_field(x, m, None, BOX, hs, res, precision="float64")
    P = np.stack(np.meshgrid(xs, ys), axis=-1)
    d = P[:, :, None, :] - x[None, None]
    d -= BOX * np.round(d / BOX)
    ref = (lucy_2d(np.linalg.norm(d, axis=-1), hs) * m).sum(-1)
    np.testing.assert_allclose(got, ref, atol=1e-12)
    with pytest.raises(ValueError, match="densities"):
        render_density_field(x, m, None, BOX, H, res, values=a)


def test_single_particle_integrates_to_its_mass():
    box = np.array([10.0, 8.0])
    mass = 1.7
    x = np.array([[9.6, 0.3]])  # its support wraps over two faces
    res = (200, 160)
    field = render_density_field(x, mass, None, box, H, res)
    pixel_area = (box[0] / res[0]) * (box[1] / res[1])
    assert field.sum() * pixel_area == pytest.approx(mass, rel=1e-3)
    # it is all there: the four corners hold the pieces of the wrapped support
    assert field[0, -1] > 0 and field[-1, 0] > 0 and field[0, 0] > 0 and field[-1, -1] > 0


def test_batch_entry_matches_numpy_entry():
    from warpvdw import Batch, Physics

    rng = np.random.default_rng(5)
    box = np.array([11.0, 11.0])
    x = rng.random((2, 40, 2)) * box
    batch = Batch(x, temperature=1.0, box=box, physics=Physics(h=H, H=5.0), dt=0.01,
                  device="cpu")
    res = (22, 22)
    xs, ys = pixel_centres(box, res)
    got = render_batch_density(batch, 1, res)
    np.testing.assert_allclose(got, numpy_field(x[1], 1.0, box, H, xs, ys), rtol=0,
                               atol=2e-5 * got.max())
    both = render_batch_density(batch, None, res)
    assert both.shape == (2, 22, 22)
    np.testing.assert_allclose(both[1], got)
    with pytest.raises(ValueError, match="replica"):
        render_batch_density(batch, 2, res)


def _assert_png(path):
    assert path.exists() and path.stat().st_size > 1000
    with Image.open(path) as im:
        assert im.format == "PNG"
        assert im.size[0] > 100 and im.size[1] > 100
        # not a blank canvas
        assert len(im.convert("RGB").getcolors(maxcolors=1 << 20) or [0] * 1000) > 10


def test_histogram_on_phase_diagram_writes_png(tmp_path):
    c = np.linspace(0.0125, 1.9875, 80)
    hist = 0.6 * np.exp(-((c - 0.15) / 0.05) ** 2) + 1.2 * np.exp(-((c - 1.3) / 0.1) ** 2)
    p = tmp_path / "one.png"
    fig = histogram_on_phase_diagram(hist, c, 0.8, p, density_floor=0.25)
    _assert_png(p)
    labels = fig.axes[0].get_legend_handles_labels()[1]
    assert any(s.startswith("exact binodal") for s in labels)
    assert any("thermostat" in s for s in labels)
    assert any(s.startswith("exact coexistence") for s in labels)
    assert_readable_figure(fig)
    # several temperatures, one NaN (an unstable replica) histogram
    many = np.stack([hist, hist * 0.8, np.full_like(hist, np.nan)])
    p2 = tmp_path / "many.png"
    histogram_on_phase_diagram(many, c, [0.7, 0.9, 1.0], p2)
    _assert_png(p2)
    with pytest.raises(ValueError, match="temperature"):
        histogram_on_phase_diagram(many, c, [0.7, 0.9], None)


def test_scene_pictures_are_labelled_and_readable():
    """The combined frame and the density image: every axis (the colour bar too) names its
    quantity in reduced units, no text below 8 pt."""
    c = np.linspace(0.0125, 1.9875, 80)
    hist = np.exp(-((c - 1.3) / 0.1) ** 2)
    field = np.random.default_rng(0).random((10, 20))
    for fig in (combined_frame(field, [20.0, 10.0], hist, c, 0.8, time=1.0, density_floor=0.25),
                density_image(field, [20.0, 10.0])):
        for ax in assert_readable_figure(fig):
            assert all("reduced units" in lab for lab in (ax.get_xlabel(), ax.get_ylabel()) if lab)


def test_frame_recorder_in_a_quench_run(tmp_path):
    from warpvdw.scenes.parameters import SceneParameters
    from warpvdw.scenes.runner import run_scene

    params = SceneParameters(n_particles=100, mean_density=0.6, aspect_ratio=1.0, steps=20,
                             sample_every=10, equilibration_steps=0)
    rec = FrameRecorder(tmp_path / "frames", params, resolution=64)
    ds = run_scene("quench", params, device="cpu", observers=[rec])
    assert rec.finished
    assert [p.name for p in rec.paths] == ["frame_0000.png", "frame_0001.png", "frame_0002.png"]
    for p in rec.paths:
        _assert_png(p)
    assert rec.times == pytest.approx([0.0, 0.5, 1.0])
    assert rec.last_field.shape == (64, 64)
    # the field holds the replica's mass: N m over the box
    area = np.prod(rec.box)
    assert rec.last_field.mean() * area == pytest.approx(params.n_particles * params.mass, rel=0.02)
    assert all(h.shape == (params.histogram_bins,) for h in rec.histograms)

    out = render_scene_outputs(ds, tmp_path, rec)
    names = {p.name for p in out}
    assert {"quench_density.png", "quench_final_frame.png", "quench_phase_histogram.png",
            "quench.gif"} <= names
    for p in out:
        assert p.exists() and p.stat().st_size > 0
    gif = next(p for p in out if p.suffix == ".gif")
    with Image.open(gif) as im:
        assert im.format == "GIF"
        assert im.n_frames == len(rec.paths) == 3


def test_frame_recorder_every_and_animation(tmp_path):
    from warpvdw.scenes.parameters import SceneParameters
    from warpvdw.scenes.runner import run_scene

    params = SceneParameters(n_particles=100, mean_density=0.6, aspect_ratio=1.0, steps=20,
                             sample_every=5, equilibration_steps=0)
    rec = FrameRecorder(tmp_path / "f", params, every=2, resolution=32, combined=False)
    run_scene("quench", params, device="cpu", observers=[rec])
    assert len(rec.paths) == 3  # samples 0, 2, 4 of 5
    gif = make_animation(rec.paths, tmp_path / "a.gif")
    with Image.open(gif) as im:
        assert im.n_frames == 3
    with pytest.raises(ValueError):
        make_animation([], tmp_path / "b.gif")
