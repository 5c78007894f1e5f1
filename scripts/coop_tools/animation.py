"""An animated GIF of a run: the platforms carrying the object, in 3D, drawn from the bag's data.

:func:`render_animation` draws, with matplotlib (Agg) and Pillow, one frame every
``speed / fps`` seconds of sim time: the object as the box of its true inertia
(:func:`coop_tools.scene_geometry.box_from_inertia`), each platform's base and moving platform as
the polygons through their joints, the six legs from U to S joint centre (thick = cylinder part,
thin = rod, as in ``/scene``) coloured by applied force (red push, blue pull, full colour at the
peak rating: :func:`coop_tools.scene.leg_force_color`), the desired CoM path (green, dashed) and
the actual path so far (orange). The geometry comes from ``RunInfo.extra["scene"]``, so any run
bag of this project can be animated. A tqdm bar shows the progress on a terminal.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, cast

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator
from mpl_toolkits.mplot3d import Axes3D
from mpl_toolkits.mplot3d.art3d import Line3D, Poly3DCollection
from numpy.typing import NDArray
from PIL import Image
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from coop_tools.scene import CYLINDER_FRACTION, leg_force_color
from coop_tools.scene_geometry import SceneError, platform_poses
from coop_tools.scene_stream import geometry_of
from coop_tools.series import RunSeries

__all__ = ["DEFAULT_FPS", "DEFAULT_SPEED", "AnimationError", "render_animation"]

F64 = NDArray[np.float64]

DEFAULT_FPS = 10.0
#: Seconds of sim time per second of animation.
DEFAULT_SPEED = 1.0
DEFAULT_SIZE_IN = (8.0, 4.5)
DEFAULT_DPI = 80
#: Colours in the GIF palette (fewer: smaller file).
PALETTE_COLORS = 128
FRAMES_MAX = 2000
_CUBE_FACES = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))


class AnimationError(ValueError):
    """The run cannot be animated (no scene geometry, no steps) or an option is out of range."""


def _box_corners(centre: F64, R: F64, edges: F64) -> F64:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return centre + (signs * 0.5 * edges) @ R.T


def _palette(frame: NDArray[np.uint8], scale_N: float) -> Image.Image:
    """One palette for every frame: the first frame's colours plus the leg and path colours.

    Thin lines cover few pixels and would lose their colour in a palette of the frame alone.
    """
    forces = np.linspace(-scale_N, scale_N, 41)
    swatch: list[tuple[float, ...]] = [leg_force_color(float(f), scale_N) for f in forces]
    swatch += [tuple(0.5 * (c + 1.0) for c in rgb) for rgb in swatch]
    swatch += [matplotlib.colors.to_rgb(c) for c in ("tab:green", "tab:orange", "black")]
    strip = (np.array(swatch) * 255.0).round().astype(np.uint8)
    block = np.repeat(strip[None, :, :], 40, axis=0).repeat(40, axis=1)
    sample = np.concatenate([frame.reshape(-1, 3), block.reshape(-1, 3)])[None, :, :]
    return Image.fromarray(sample).quantize(colors=PALETTE_COLORS, method=Image.Quantize.MEDIANCUT)


def render_animation(
    series: RunSeries,
    path: Path | str,
    *,
    fps: float = DEFAULT_FPS,
    speed: float = DEFAULT_SPEED,
    size_in: tuple[float, float] = DEFAULT_SIZE_IN,
    dpi: int = DEFAULT_DPI,
    progress: bool | None = None,
) -> Path:
    """Write the GIF of ``series`` to ``path`` and return it.

    ``progress`` shows a tqdm bar (default: when stderr is a terminal).

    Raises:
        AnimationError: the run has fewer than 2 steps or no scene geometry; ``fps``, ``speed``
            or ``dpi`` is not positive; the animation would have more than
            :data:`FRAMES_MAX` frames.
        OSError: ``path`` cannot be written.
    """
    if not (fps > 0.0 and speed > 0.0 and dpi > 0):
        raise AnimationError(f"fps ({fps}), speed ({speed}) and dpi ({dpi}) must be positive")
    try:
        geom = geometry_of(series.info)
    except SceneError as exc:
        raise AnimationError(f"the run's scene geometry is malformed: {exc}") from exc
    if geom is None:
        raise AnimationError("the bag's /run_info has no scene geometry (recorded before it)")
    K = series.n_steps
    if K < 2:
        raise AnimationError(f"the run has {K} step(s); an animation needs at least 2")
    dt = series.info.dt_s
    frame_dt = speed / fps
    n_frames = int((K - 1) * dt / frame_dt) + 1
    if n_frames > FRAMES_MAX:
        raise AnimationError(
            f"{n_frames} frames exceed {FRAMES_MAX}; raise the speed or lower the fps"
        )
    steps = np.unique(np.minimum(np.rint(np.arange(n_frames) * frame_dt / dt), K - 1).astype(int))
    p_W = np.asarray(series.p_W, dtype=np.float64)
    R_WO = Rotation.from_quat(np.asarray(series.q_WO, dtype=np.float64)).as_matrix()
    force = np.asarray(series.leg_force, dtype=np.float64)
    N = len(geom.platforms)

    fig = plt.figure(figsize=size_in, dpi=dpi)
    ax = cast(Axes3D, fig.add_axes((0.0, 0.02, 0.6, 0.9), projection="3d"))
    top = fig.add_axes((0.68, 0.14, 0.3, 0.7))  # top view of the CoM paths, zoomed in
    d_mm = geom.desired_path_W[:, :2] * 1e3
    top.plot(d_mm[:, 0], d_mm[:, 1], color="tab:green", linestyle="--", lw=1.0)
    (actual_top,) = top.plot([], [], color="tab:orange", lw=1.5)
    (now_top,) = top.plot([], [], "o", color="tab:orange", ms=4)
    xy_mm = np.vstack([d_mm, p_W[:, :2] * 1e3])
    pad = 0.1 * float(np.ptp(xy_mm, axis=0).max()) + 1.0
    top.set_xlim(xy_mm[:, 0].min() - pad, xy_mm[:, 0].max() + pad)
    top.set_ylim(xy_mm[:, 1].min() - pad, xy_mm[:, 1].max() + pad)
    top.set_aspect("equal", adjustable="box")
    top.set_xlabel("x [mm]", fontsize=8)
    top.set_ylabel("y [mm]", fontsize=8)
    top.set_title("CoM path, top view", fontsize=8)
    top.tick_params(labelsize=7)
    pts = np.vstack([geom.base_joints_W.reshape(-1, 3), p_W, geom.desired_path_W])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = 0.5 * (lo + hi), 0.5 * float((hi - lo).max()) + 0.3
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.view_init(elev=20.0, azim=-60.0)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(4))
    ax.tick_params(labelsize=7)
    d = geom.desired_path_W
    ax.plot(d[:, 0], d[:, 1], d[:, 2], color="tab:green", linestyle="--", lw=1.0, label="desired")
    (actual,) = ax.plot([], [], [], color="tab:orange", lw=1.5, label="actual")
    for i in range(N):
        b = geom.base_joints_W[i]
        ring = np.vstack([b, b[:1]])
        ax.plot(ring[:, 0], ring[:, 1], ring[:, 2], color="0.35", lw=2.0)
    box = Poly3DCollection([], facecolor=(0.55, 0.45, 0.35, 0.45), edgecolor="0.25")
    ax.add_collection3d(box)
    tops = [ax.plot([], [], [], color="0.3", lw=2.0)[0] for _ in range(N)]
    cyl: list[list[Line3D]] = []
    rods: list[list[Line3D]] = []
    for _ in range(N):
        cyl.append([ax.plot([], [], [], lw=4.0, solid_capstyle="butt")[0] for _ in range(6)])
        rods.append([ax.plot([], [], [], lw=2.0, solid_capstyle="butt")[0] for _ in range(6)])
    ax.legend(loc="upper left", fontsize=7)
    title = fig.suptitle("", fontsize=9)

    frames: list[Image.Image] = []
    palette: Image.Image | None = None
    show = sys.stderr.isatty() if progress is None else progress
    try:
        for k in tqdm(steps.tolist(), desc="animation", unit="frame", disable=not show):
            _, _, a = platform_poses(geom, p_W[k], R_WO[k])
            corners = _box_corners(p_W[k], R_WO[k] @ geom.R_O_box, geom.box_size_O)
            box.set_verts([corners[list(f)] for f in _CUBE_FACES])
            trail = p_W[: k + 1 : max(1, (k + 1) // 400)]
            actual.set_data_3d(trail[:, 0], trail[:, 1], trail[:, 2])
            actual_top.set_data(trail[:, 0] * 1e3, trail[:, 1] * 1e3)
            now_top.set_data([p_W[k, 0] * 1e3], [p_W[k, 1] * 1e3])
            for i in range(N):
                ring = np.vstack([a[i], a[i][:1]])
                tops[i].set_data_3d(ring[:, 0], ring[:, 1], ring[:, 2])
                c_len = CYLINDER_FRACTION * float(geom.leg_min_m[i])
                for j in range(6):
                    b_j, a_j = geom.base_joints_W[i, j], a[i, j]
                    u = (a_j - b_j) / np.linalg.norm(a_j - b_j)
                    mid = b_j + min(c_len, float(np.linalg.norm(a_j - b_j))) * u
                    rgb = leg_force_color(float(force[k, i, j]), float(geom.force_peak_N[i]))
                    cyl[i][j].set_data_3d(*np.column_stack([b_j, mid]))
                    cyl[i][j].set_color(rgb)
                    rods[i][j].set_data_3d(*np.column_stack([mid, a_j]))
                    rods[i][j].set_color(tuple(0.5 * (c + 1.0) for c in rgb))
            title.set_text(
                f"scenario {series.info.scenario}, law {series.info.law}: t = {k * dt:5.2f} s   "
                f"legs: red push, blue pull (full at {geom.force_peak_N.max():g} N)"
            )
            fig.canvas.draw()
            canvas: Any = fig.canvas
            pixels = np.asarray(canvas.buffer_rgba())[..., :3].copy()
            if palette is None:
                palette = _palette(pixels, float(geom.force_peak_N.max()))
            frames.append(
                Image.fromarray(pixels).quantize(palette=palette, dither=Image.Dither.NONE)
            )
    finally:
        plt.close(fig)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(
        out,
        save_all=True,
        append_images=frames[1:],
        duration=round(1000.0 / fps),
        loop=0,
        optimize=True,
    )
    return out
