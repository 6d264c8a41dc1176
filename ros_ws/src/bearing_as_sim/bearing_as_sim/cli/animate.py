"""Animate a run: `python -m bearing_as_sim.animate RUN_DIR|BAG --out FILE.gif|FILE.mp4`.

Two views side by side, a top view (x-y) and a 3-D view, each with the true drones, their estimates, the
graph's edges, the elapsed simulated time and lambda4; with a limited camera (docs/method.md, "Sensing
constraints") each drone's heading in the 3-D view and, when F < 360, its field-of-view wedge (half-angle F/2
about the heading, a short cone not longer than the sensing range) in the top view. Input:
- RUN_DIR (a bringup's --out): trajectory.npz (true positions, estimates and headings at the recorded
  steps, and the camera), the edges from summary.json, lambda4 from series.npz;
- BAG (bringup --record): /sim/markers (positions, estimates, edges and FoV wedges, published at a
  wall-clock rate), the headings from the orientations of /sim/ground_truth and lambda4 from /sim/metrics.
`--fps` frames per video second, `--speed` simulated seconds per video second, `--duration` simulated
seconds to render (from 0). GIF needs only Pillow; MP4 needs imageio + imageio-ffmpeg.

Exit codes: 0 done; 2 bad input (missing files, unreadable or truncated bag, MP4 without its encoder).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from bearing_as_sim.cli.common import CliError, run_cli

FIG_SIZE = (8.0, 3.6)  # inches; with DPI, 640 x 288 pixels: small files, fast frames
DPI = 80


# ------------------------------------------------------------------------------------------- input
class Track:
    """What is drawn: times t (T,), positions p and estimates p_hat (T, N, 3), edges (E, 2), lambda4 at its
    own times (t_l4, l4), and the cameras: headings psi (T, N) [rad] or None, fov [deg] and the wedge length
    [m] (the sensing range; 0 = none given)."""

    def __init__(self, t, p, p_hat, edges, t_l4, l4, psi=None, fov: float = 360.0, reach: float = 0.0):
        self.t, self.p, self.p_hat = np.asarray(t, float), np.asarray(p, float), np.asarray(p_hat, float)
        self.edges = np.asarray(edges, dtype=int).reshape(-1, 2)
        self.t_l4, self.l4 = np.asarray(t_l4, float), np.asarray(l4, float)
        self.psi = None if psi is None else np.asarray(psi, float).reshape(self.p.shape[:2])
        self.fov, self.reach = float(fov), float(reach)

    @property
    def cameras(self) -> bool:
        """Headings are drawn only for a limited camera (the paper's sensor has no direction)."""
        return self.psi is not None and (self.fov < 360.0 or self.reach > 0.0)

    def index(self, t: float) -> int:
        return max(0, int(np.searchsorted(self.t, t, side="right")) - 1)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, float]:
        """The latest sample at or before t (a picture shows what was known then)."""
        k = self.index(t)
        j = int(np.searchsorted(self.t_l4, t, side="right")) - 1
        return self.p[k], self.p_hat[k], (float(self.l4[j]) if j >= 0 else float("nan"))


WEDGE_ARC = 12   # segments of a wedge's arc


def wedge(q: np.ndarray, psi: float, fov: float, length: float) -> np.ndarray:
    """(WEDGE_ARC + 3, 2) closed outline in x-y of the FoV wedge of a camera at q heading psi: q, the rim from
    psi - F/2 to psi + F/2 at radius `length`, q."""
    ang = psi + np.radians(fov / 2.0) * np.linspace(-1.0, 1.0, WEDGE_ARC + 1)
    rim = q[:2] + length * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    return np.vstack([q[:2], rim, q[:2]])


def parse_edges(text: str) -> list[tuple[int, int]]:
    return [tuple(int(v) for v in e.split("-")) for e in text.split(",") if e]


def track_from_run_dir(run_dir: str) -> Track:
    paths = {k: os.path.join(run_dir, k) for k in ("trajectory.npz", "summary.json", "series.npz")}
    for name, path in paths.items():
        if not os.path.exists(path):
            raise CliError(f"{run_dir} has no {name} (a bringup --out folder is needed, or a bag)")
    try:
        with np.load(paths["trajectory.npz"]) as z:
            t, p, p_hat = z["t"], z["p"], z["p_hat"]
            # runs written before the headings were recorded have none: drawn without cameras
            psi = z["psi"] if "psi" in z.files else None
            fov = float(z["fov"]) if "fov" in z.files else 360.0
            reach = float(z["sensing_range"]) if "sensing_range" in z.files else 0.0
        with open(paths["summary.json"], encoding="utf-8") as fh:
            edges = parse_edges(json.load(fh).get("edges") or "")
        with np.load(paths["series.npz"]) as z:
            t_l4, l4 = z["t"], z["lambda4"]
    except (OSError, ValueError, KeyError) as exc:
        raise CliError(f"cannot read {run_dir}: {' '.join(str(exc).split())}") from None
    if t.size == 0:
        raise CliError(f"{paths['trajectory.npz']} holds no recorded step")
    return Track(t, p, p_hat, edges, t_l4, l4, psi, fov, reach)


def track_from_bag(bag: str) -> Track:
    from bearing_as_sim.cli.bag import METRICS, metrics_series, read_bag, stamp_s

    data = read_bag(bag, ["/sim/markers", "/sim/ground_truth", METRICS])
    rows = []
    edges = None
    camera = None   # (fov, length) from the first FoV wedge marker: its two rays from the drone
    for _, arr in data["/sim/markers"]:
        by_ns = {m.ns: m for m in arr.markers}
        if "drones" not in by_ns or "estimates" not in by_ns:
            continue
        p = np.array([[q.x, q.y, q.z] for q in by_ns["drones"].points])
        p_hat = np.array([[q.x, q.y, q.z] for q in by_ns["estimates"].points])
        if edges is None and "edges" in by_ns:
            # the line list holds both ends of each edge: the same numbers as the drones' points
            ends = np.array([[q.x, q.y, q.z] for q in by_ns["edges"].points]).reshape(-1, 2, 3)
            edges = [[int(np.argmin(np.linalg.norm(p - e, axis=1))) for e in pair] for pair in ends]
        if camera is None and "fov" in by_ns and len(by_ns["fov"].points) >= 4:
            camera = wedge_camera(np.array([[q.x, q.y, q.z] for q in by_ns["fov"].points[:4]]))
        rows.append((stamp_s(by_ns["drones"].header.stamp), p, p_hat))
    if not rows:
        raise CliError(f"the bag {bag} has no /sim/markers messages to draw")
    rows.sort(key=lambda r: r[0])
    series = metrics_series(data[METRICS]) if data[METRICS] else {"t": np.zeros(0), "lambda4": np.zeros(0)}
    # headings: the yaw of the ground-truth orientations (rotations about z), published with the markers
    yaw = {stamp_s(m.header.stamp): [2.0 * np.arctan2(q.orientation.z, q.orientation.w) for q in m.poses]
           for _, m in data["/sim/ground_truth"]}
    psi = [yaw.get(r[0]) for r in rows]
    n = len(rows[0][1])
    psi = np.array(psi, dtype=float) if all(v is not None and len(v) == n for v in psi) else None
    fov, reach = camera if camera is not None else (360.0, 0.0)
    return Track([r[0] for r in rows], [r[1] for r in rows], [r[2] for r in rows], edges or [],
                 series["t"], series["lambda4"], psi, fov, reach)


def wedge_camera(pts: np.ndarray) -> tuple[float, float]:
    """(fov [deg], length [m]) of a FoV wedge marker from its first four points: the drone, the rim at
    psi - F/2, the drone, the rim at psi + F/2 (ros.visuals.fov_segments)."""
    a, b = pts[1] - pts[0], pts[3] - pts[2]
    turn = np.degrees(np.arctan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])) % 360.0
    return float(turn), float(np.linalg.norm(a[:2]))


def load_track(source: str) -> Track:
    if not os.path.exists(source):
        raise CliError(f"no run folder or bag at {source}")
    if os.path.isdir(source) and os.path.exists(os.path.join(source, "metadata.yaml")) \
            or any(f.endswith(".mcap") for f in (os.listdir(source) if os.path.isdir(source) else [])):
        return track_from_bag(source)
    return track_from_run_dir(source)


# ------------------------------------------------------------------------------------------ frames
def frame_times(t_end: float, fps: float, speed: float, duration: float | None) -> np.ndarray:
    """Simulated time of each frame: one every speed / fps seconds from 0 to min(duration, t_end)."""
    end = t_end if duration is None else min(duration, t_end)
    return np.arange(0.0, end + 1e-9, speed / fps)


class Scene:
    """The figure (top view + 3-D view) and the artists updated at every frame."""

    def __init__(self, track: Track):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        self.plt = plt
        self.track = track
        allp = np.concatenate([track.p.reshape(-1, 3), track.p_hat.reshape(-1, 3)])
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        pad = 0.1 * float(np.max(hi - lo)) + 0.5
        self.fig = plt.figure(figsize=FIG_SIZE, dpi=DPI)
        self.ax2 = self.fig.add_subplot(1, 2, 1)
        self.ax3 = self.fig.add_subplot(1, 2, 2, projection="3d")
        self.ax2.set_xlim(lo[0] - pad, hi[0] + pad)
        self.ax2.set_ylim(lo[1] - pad, hi[1] + pad)
        self.ax2.set_aspect("equal")
        self.ax2.set_xlabel("x [m]", fontsize=8)
        self.ax2.set_ylabel("y [m]", fontsize=8)
        self.ax2.set_title("top view", fontsize=9)
        for a, (l, h) in zip("xyz", zip(lo - pad, hi + pad)):
            getattr(self.ax3, f"set_{a}lim")(l, h)
        self.ax3.set_title("3-D", fontsize=9)
        for ax in (self.ax2, self.ax3):
            ax.tick_params(labelsize=7)
        e = len(track.edges)
        self.edges2 = [self.ax2.plot([], [], "-", color="0.6", lw=0.8)[0] for _ in range(e)]
        self.edges3 = [self.ax3.plot([], [], [], "-", color="0.6", lw=0.8)[0] for _ in range(e)]
        self.drones2, = self.ax2.plot([], [], "o", color="tab:blue", ms=6, label="drones")
        self.est2, = self.ax2.plot([], [], "s", color="tab:orange", ms=4, mfc="none", label="estimates")
        self.drones3, = self.ax3.plot([], [], [], "o", color="tab:blue", ms=5)
        self.est3, = self.ax3.plot([], [], [], "s", color="tab:orange", ms=3, mfc="none")
        # cameras: short cones, a sixth of the scene (or the sensing range if shorter): a range of several
        # metres drawn to scale would cover the view
        n = track.p.shape[1] if track.cameras else 0
        self.cone = float(np.max(hi - lo) + 2 * pad) / 6.0
        if track.reach > 0:
            self.cone = min(self.cone, track.reach)
        wedges = n if track.fov < 360.0 else 0
        self.wedges2 = [self.ax2.plot([], [], "-", color="tab:green", lw=0.7, alpha=0.7)[0] for _ in range(wedges)]
        self.heads3 = [self.ax3.plot([], [], [], "-", color="tab:green", lw=1.0)[0] for _ in range(n)]
        self.ax2.legend(fontsize=7, loc="upper right")
        self.text = self.fig.text(0.5, 0.02, "", ha="center", fontsize=9)
        self.fig.tight_layout(rect=(0, 0.06, 1, 1))
        # blitting: the axes (ticks, panes, labels) are drawn once; each frame restores that background and
        # draws only the moving artists (a full redraw of the 3-D axes costs ~10x more)
        self.moving = [(self.ax2, a) for a in self.edges2 + self.wedges2 + [self.drones2, self.est2]] + \
                      [(self.ax3, a) for a in self.edges3 + self.heads3 + [self.drones3, self.est3]]
        for _, a in self.moving:
            a.set_animated(True)
        self.text.set_animated(True)
        self.fig.canvas.draw()
        self.background = self.fig.canvas.copy_from_bbox(self.fig.bbox)

    def frame(self, t: float) -> np.ndarray:
        """RGB pixels (H, W, 3) of the scene at simulated time t."""
        p, p_hat, l4 = self.track.at(t)
        for k, (i, j) in enumerate(self.track.edges):
            xs, ys, zs = [p[i, 0], p[j, 0]], [p[i, 1], p[j, 1]], [p[i, 2], p[j, 2]]
            self.edges2[k].set_data(xs, ys)
            self.edges3[k].set_data_3d(xs, ys, zs)
        if self.heads3:
            psi = self.track.psi[self.track.index(t)]
            for i, w in enumerate(self.wedges2):
                w.set_data(*wedge(p[i], psi[i], self.track.fov, self.cone).T)
            for i, h in enumerate(self.heads3):
                d = self.cone * np.array([np.cos(psi[i]), np.sin(psi[i]), 0.0])
                h.set_data_3d(*np.stack([p[i], p[i] + d]).T)
        self.drones2.set_data(p[:, 0], p[:, 1])
        self.est2.set_data(p_hat[:, 0], p_hat[:, 1])
        self.drones3.set_data_3d(p[:, 0], p[:, 1], p[:, 2])
        self.est3.set_data_3d(p_hat[:, 0], p_hat[:, 1], p_hat[:, 2])
        self.text.set_text(f"t = {t:6.2f} s    lambda4 = {l4:.4g}")
        canvas = self.fig.canvas
        canvas.restore_region(self.background)
        for ax, a in self.moving:
            ax.draw_artist(a)
        self.fig.draw_artist(self.text)
        return np.asarray(self.fig.canvas.buffer_rgba())[:, :, :3].copy()

    def close(self) -> None:
        self.plt.close(self.fig)


# ------------------------------------------------------------------------------------------ writers
class GifWriter:
    """Pillow only: frames kept as palette images (about 1/3 of RGB), written at close."""

    def __init__(self, path: str, fps: float):
        self.path, self.ms = path, int(round(1000.0 / fps))
        self.frames = []

    def add(self, rgb: np.ndarray) -> None:
        from PIL import Image

        self.frames.append(Image.fromarray(rgb).quantize(colors=64, method=Image.Quantize.FASTOCTREE))

    def close(self) -> None:
        self.frames[0].save(self.path, save_all=True, append_images=self.frames[1:], duration=self.ms, loop=0,
                            optimize=True)


class Mp4Writer:
    def __init__(self, path: str, fps: float):
        try:
            import imageio.v2 as imageio
            import imageio_ffmpeg  # noqa: F401 - the encoder binary ships with it
        except ImportError:
            raise CliError("MP4 needs imageio and imageio-ffmpeg (pip install imageio imageio-ffmpeg); "
                           "a .gif needs only Pillow") from None
        self.w = imageio.get_writer(path, fps=fps, codec="libx264", quality=6, macro_block_size=16,
                                    ffmpeg_log_level="error")

    def add(self, rgb: np.ndarray) -> None:
        self.w.append_data(rgb)

    def close(self) -> None:
        self.w.close()


def make_writer(path: str, fps: float):
    ext = os.path.splitext(path)[1].lower()
    if ext == ".gif":
        return GifWriter(path, fps)
    if ext == ".mp4":
        return Mp4Writer(path, fps)
    raise CliError(f"--out must end in .gif or .mp4, got {path!r}")


def animate(source: str, out: str, fps: float = 10.0, speed: float = 1.0, duration: float | None = None,
            progress: bool = True) -> dict:
    """Render; returns {frames, seconds (wall), sim_seconds}."""
    from tqdm import tqdm

    for name, v in (("--fps", fps), ("--speed", speed)):
        if not (v > 0 and np.isfinite(v)):
            raise CliError(f"{name} must be a positive number, got {v!r}")
    if duration is not None and not duration > 0:
        raise CliError(f"--duration must be positive, got {duration!r}")
    writer_cls_check = os.path.splitext(out)[1].lower()
    if writer_cls_check not in (".gif", ".mp4"):
        raise CliError(f"--out must end in .gif or .mp4, got {out!r}")
    t0 = time.monotonic()
    track = load_track(source)
    times = frame_times(float(track.t[-1]), fps, speed, duration)
    if os.path.dirname(out):
        os.makedirs(os.path.dirname(out), exist_ok=True)
    writer = make_writer(out, fps)
    scene = Scene(track)
    try:
        for t in tqdm(times, desc="animate", unit="frame", disable=not progress, leave=False):
            writer.add(scene.frame(float(t)))
    finally:
        scene.close()
    writer.close()
    return {"frames": int(times.size), "seconds": time.monotonic() - t0, "sim_seconds": float(times[-1])}


def build_parser():
    p = argparse.ArgumentParser(prog="python -m bearing_as_sim.animate", description=__doc__.split("\n\n")[0])
    p.add_argument("source", metavar="RUN_DIR|BAG", help="a bringup --out folder or a bag from --record")
    p.add_argument("--out", required=True, help="FILE.gif (Pillow) or FILE.mp4 (imageio-ffmpeg)")
    p.add_argument("--fps", type=float, default=10.0, help="frames per video second (default 10)")
    p.add_argument("--speed", type=float, default=1.0, help="simulated seconds per video second (default 1)")
    p.add_argument("--duration", type=float, default=None, help="simulated seconds to render (default: all)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(argv=None) -> int:
    def _main(av):
        a = build_parser().parse_args(av)
        r = animate(a.source, a.out, a.fps, a.speed, a.duration, progress=not a.quiet)
        print(f"animate: {a.out} ({r['frames']} frames, {r['sim_seconds']:.1f} simulated s, rendered in "
              f"{r['seconds']:.1f} s)")
        return 0

    return run_cli(_main, argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
