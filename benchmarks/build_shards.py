"""Speed and size of `data_prep.build_shards` on a generated sample of realistic size.

    python -m benchmarks.build_shards [--videos 64] [--workers 1 2] [--frames-per-phase 4]
        [--runner direct dask]

Videos are 240x427, 4 s at 12 fps (VP9 WebM, textured background), with the 20BN domain.
Prints, per worker count: videos/s and videos/s per worker, the share of the per-video time
spent decoding video and encoding JPEG, the build's own overhead (everything that is neither
decoding nor JPEG encoding, over the whole build) and bytes per written video, projected to
the paper's 132,853 videos beside the 773 GB of the original prepared data. A decode-only pass
over the same videos (every frame, nothing else) is timed alongside as the floor. Peak memory:
the resident set of the main process and of the largest worker process, so far (Linux).
`--runner direct dask` adds, per worker count and after the local build on the same input,
the same build on Beam's DirectRunner (multi-process) and on Beam's Dask runner (a
`LocalCluster` of that many worker processes, started and closed inside the timed loop;
there a chunk of `--videos-per-shard` videos is the unit of parallel work).
"""

from __future__ import annotations

import argparse
import json
import resource
import tempfile
import time
from pathlib import Path

from gp_jax.data import build as bd
from gp_jax.envs import twentybn
from gp_jax.envs.twentybn import source
from gp_jax.envs.twentybn.sample import make_sample

PAPER_VIDEOS = 132_853
ORIGINAL_BYTES = 773e9
TARGET_BYTES = 40e9


def decode_all(videos: list[Path]) -> float:
    """Seconds to decode every frame of the videos (one process)."""
    import av

    t = time.perf_counter()
    for p in videos:
        with av.open(str(p)) as c:
            for _ in c.decode(c.streams.video[0]):
                pass
    return time.perf_counter() - t


def peak_rss() -> tuple[int, int]:
    """Peak resident bytes of this process and of its largest child process so far."""
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: kB
    child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024
    return own, child


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--videos", type=int, default=64)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--frames-per-phase", type=int, default=bd.BuildConfig.frames_per_phase)
    ap.add_argument("--videos-per-shard", type=int, default=bd.BuildConfig.videos_per_shard)
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--texture", type=float, default=14.0)
    ap.add_argument("--dir", default=None, help="work folder (default: a temporary one)")
    ap.add_argument(
        "--runner", nargs="+", choices=("direct", "dask"), default=[],
        help="Beam runners to time beside the local build",
    )  # fmt: skip
    args = ap.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(args.dir or tmp)
        sample = work / "sample"
        t = time.perf_counter()
        make_sample(
            sample, videos=args.videos, seed=0, seconds=args.seconds, width=427,
            texture=args.texture,
        )  # fmt: skip
        print(f"sample: {args.videos} videos 240x427, {args.seconds:g} s at 12 fps, "
              f"generated in {time.perf_counter() - t:.1f} s")  # fmt: skip
        vids = sorted((sample / "videos").glob("*.webm"))
        mb = sum(p.stat().st_size for p in vids) / len(vids) / 1e3
        floor = decode_all(vids)
        print(f"videos: {mb:.1f} kB each; decode-only pass: {len(vids) / floor:.1f} videos/s")
        domain = twentybn.build_domain()
        rows = []
        runs = [(w, r) for r in ["local", *args.runner] for w in args.workers]
        for w, name in runs:
            out = work / f"out-w{w}-{name}"
            cfg = bd.BuildConfig(
                frames_per_phase=args.frames_per_phase, workers=w,
                videos_per_shard=args.videos_per_shard,
            )  # fmt: skip
            t_read = time.perf_counter()
            listing = source.ssv2_listing(
                sample / "labels", sample / "videos", [sample / "boxes"], domain,
                with_boxes=name == "local",
            )  # fmt: skip
            rep = bd.build(
                listing, out, domain, cfg, bd.Runner(name), progress=False, t_start=t_read
            )
            own, child = peak_rss()
            c, tm = rep["counts"], rep["timing"]
            n = c["processed_this_run"]
            busy = tm["video_s"]  # summed over workers
            rows.append(
                {
                    "workers": w if name == "local" else f"{w} (beam {name})",
                    "peak_rss_main": own,
                    "peak_rss_worker": child,
                    "videos": n,
                    "written": c["written"],
                    "videos_per_s": n / tm["process_s"],
                    "per_worker": n / tm["process_s"] / w,
                    "decode_share": tm["decode_s"] / busy,
                    "jpeg_share": tm["encode_s"] / busy,
                    # the whole build, wall time x workers: what is neither decoding nor JPEG
                    "overhead": 1 - (tm["decode_s"] + tm["encode_s"]) / (tm["total_s"] * w),
                    # the same for the video loop alone (no start-up: reading labels and
                    # boxes, importing tfds, finalizing the metadata)
                    "loop_overhead": 1 - (tm["decode_s"] + tm["encode_s"]) / (tm["process_s"] * w),
                    "fixed_s": tm["total_s"] - tm["process_s"],
                    "bytes_per_video": c["bytes_per_written_video"],
                    "total_s": tm["total_s"],
                }
            )
        print()
        print("| workers | videos/s | videos/s per worker | decode share | JPEG share | "
              "overhead | loop overhead | fixed s | bytes/video | total s | peak RSS main / "
              "worker |")  # fmt: skip
        print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for r in rows:
            print(
                f"| {r['workers']} | {r['videos_per_s']:.1f} | {r['per_worker']:.1f} | "
                f"{r['decode_share']:.0%} | {r['jpeg_share']:.0%} | {r['overhead']:.0%} | "
                f"{r['loop_overhead']:.0%} | {r['fixed_s']:.2f} | "
                f"{r['bytes_per_video'] / 1e3:.1f} kB | {r['total_s']:.1f} | "
                f"{r['peak_rss_main'] / 1e9:.2f} / {r['peak_rss_worker'] / 1e9:.2f} GB |"
            )
        bpv = rows[0]["bytes_per_video"]
        full = bpv * PAPER_VIDEOS
        print()
        print(f"projected size of the paper's {PAPER_VIDEOS:,} videos at K="
              f"{args.frames_per_phase}: {full / 1e9:.1f} GB (target <= {TARGET_BYTES / 1e9:.0f} "
              f"GB), 1/{ORIGINAL_BYTES / full:.0f} of the original {ORIGINAL_BYTES / 1e9:.0f} GB")  # fmt: skip
        print(f"single-worker build vs decode-only floor: {rows[0]['videos_per_s']:.1f} vs "
              f"{len(vids) / floor:.1f} videos/s ({rows[0]['videos_per_s'] * floor / len(vids):.2f}x)")  # fmt: skip
        print(json.dumps({"rows": rows, "projected_gb": full / 1e9}, indent=None))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
