"""Render time of the animation: `python -m bearing_as_sim.bench animate [--duration 60] [--fps 10]
[--n 7] [--keep DIR]`.

Makes one run (`python -m bearing_as_sim.bringup`, ROS 2 lockstep: the animation reads the run's
trajectory.npz, which the in-process transport does not write), then renders it with `python -m bearing_as_sim.animate` to GIF and, when imageio-ffmpeg is
installed, to MP4, and prints each render's wall time and file size. Wall time, since that is what a user
waits for (the machine's load counts). Ends with one JSON line {"frames", "gif_s", "mp4_s", "gif_mb",
"mp4_mb", "target_s"}; mp4_s and mp4_mb are null without the encoder. The target (a 60 s run in at most
30 s per format) is reported, never asserted.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

TARGET_S = 30


def run(cmd: list) -> tuple[float, str]:
    """Run a command of this package; (wall seconds, stdout). Raises RuntimeError with its last line."""
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", *cmd], capture_output=True, text=True)
    wall = time.monotonic() - t0
    if r.returncode != 0:
        tail = (r.stderr.strip() or r.stdout.strip()).splitlines()[-1:] or ["(no output)"]
        raise RuntimeError(f"{' '.join(cmd[:1])} exited {r.returncode}: {tail[0]}")
    return wall, r.stdout


def render(run_dir: str, out: str, fps: float) -> dict:
    wall, text = run(["bearing_as_sim.animate", run_dir, "--out", out, "--fps", str(fps), "--quiet"])
    m = re.search(r"\((\d+) frames", text)
    return {"seconds": wall, "frames": int(m.group(1)) if m else None, "mb": os.path.getsize(out) / 1e6}


def mp4_available() -> bool:
    try:
        import imageio  # noqa: F401
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return False
    return True


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m bearing_as_sim.bench animate", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--duration", type=float, default=60.0, help="simulated seconds of the run (default 60)")
    p.add_argument("--fps", type=float, default=10.0, help="frames per video second (default 10)")
    p.add_argument("--n", type=int, default=7, help="drones (default 7)")
    p.add_argument("--keep", default=None, help="keep the run and the videos in this new folder")
    try:
        args = p.parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)
    if not (args.duration > 0 and args.fps > 0) or args.n < 2:
        print("error: --duration and --fps must be > 0 and --n >= 2", file=sys.stderr)
        return 2
    if args.keep and os.path.exists(args.keep) and os.listdir(args.keep):
        print(f"error: --keep {args.keep} exists and is not empty", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="bench_animate_") as tmp:
        base = args.keep or tmp
        run_dir = os.path.join(base, "run")
        try:
            wall, _ = run(["bearing_as_sim.bringup", "--n", str(args.n),
                           "--duration", str(args.duration), "--step-timeout", "30",  # a loaded machine
                           "--out", run_dir, "--quiet"])
            print(f"run: {args.n} drones, {args.duration:g} simulated s, made in {wall:.1f} s")
            gif = render(run_dir, os.path.join(base, "run.gif"), args.fps)
            print(f"GIF: {gif['frames']} frames in {gif['seconds']:.1f} s, {gif['mb']:.2f} MB")
            mp4 = None
            if mp4_available():
                mp4 = render(run_dir, os.path.join(base, "run.mp4"), args.fps)
                print(f"MP4: {mp4['frames']} frames in {mp4['seconds']:.1f} s, {mp4['mb']:.2f} MB")
            else:
                print("MP4: skipped (pip install imageio imageio-ffmpeg)")
        except RuntimeError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    print(f"target: a {args.duration:g} s run rendered in <= {TARGET_S:g} s per format (reported, not asserted)")
    print(json.dumps({"frames": gif["frames"], "gif_s": round(gif["seconds"], 2),
                      "mp4_s": None if mp4 is None else round(mp4["seconds"], 2),
                      "gif_mb": round(gif["mb"], 3), "mp4_mb": None if mp4 is None else round(mp4["mb"], 3),
                      "target_s": TARGET_S}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
