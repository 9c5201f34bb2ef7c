"""What the records cost: bytes per video, projected to all of SSv2 beside the original's data.

    python -m benchmarks.record_bytes [--clips DIR] [--sample-videos 24] [--k 4] [--out SCRATCH]

Builds records (the 20BN domain, the default keyframe rule, K frames per phase) from
  * the 13 Something-Else example clips, when `--clips DIR` names them (their
    `annotated_videos/` frames and `annotations.json`; `benchmarks/real_clips.py`), and
  * a generated sample (`data_prep.make_sample`: 427- or 320-px-wide VP9 videos of 3 s),
and prints per source the videos written, the serialized record bytes per written video and
the share of it that is JPEG frames, the shard files' bytes per video (array_record pads a
shard to 64 KiB blocks, and a small build's empty val/test shards count too: at 256 videos a
shard the padding is under 1%), and the record bytes times the 220,847 SSv2 videos beside the
773 GB of the original code's prepared data. The projection counts every SSv2 video as
written; the test split (no labels) and the videos without boxes would not be, so it is an
upper bound.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from typing import Any

from gp_jax.data import build as bd
from gp_jax.data import manifest, records
from gp_jax.envs import twentybn
from gp_jax.envs.twentybn import sample as smp
from gp_jax.envs.twentybn import source, ssv2

SSV2_VIDEOS = 220_847  # train 168,913 + validation 24,777 + test 27,157
ORIGINAL_BYTES = 773e9  # the original code's prepared 20BN data


def _record_bytes(data_dir: Path) -> tuple[int, int]:
    """(serialized bytes of every record, bytes of their JPEG frames) of a build."""
    from array_record.python import array_record_module

    serialized = 0
    for path in sorted((data_dir / records.PARTS_DIR).glob("*.array_record")):
        reader = array_record_module.ArrayRecordReader(str(path))
        try:
            serialized += sum(len(r) for r in reader.read_all())
        finally:
            reader.close()
    frames = 0
    for split in records.splits(data_dir):
        for ex in records.open_split(data_dir, split):
            frames += sum(len(b) for k in records.FRAME_KEYS for b in ex[k])
    return serialized, frames


def measure(name: str, listing: Any, out: Path, domain: bd.Domain, k: int) -> dict[str, Any]:
    """Builds `listing` into `out`; its written videos, shard and record bytes."""
    cfg = bd.BuildConfig(frames_per_phase=k, val_fraction=0.0)
    report = bd.build(listing, out, domain, cfg, progress=False)
    c = report["counts"]
    serialized, frames = _record_bytes(out)
    return {"source": name, "written": c["written"], "videos": c["videos"],
            "shard_bytes": c["bytes"], "record_bytes": serialized, "frame_bytes": frames}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=Path, default=None, help="the Something-Else clips")
    ap.add_argument("--sample-videos", type=int, default=24, help="videos of the sample")
    ap.add_argument("--k", type=int, default=4, help="keyframes per phase")
    ap.add_argument("--out", type=Path, default=None, help="scratch folder (a temp dir)")
    args = ap.parse_args(argv)
    scratch = args.out or Path(tempfile.mkdtemp(prefix="record_bytes-"))
    scratch.mkdir(parents=True, exist_ok=True)
    domain = twentybn.build_domain()
    rows = []
    if args.clips is not None:
        from benchmarks import real_clips

        clips = json.loads(real_clips.ANNOTATIONS.read_text())["clips"]
        path = real_clips.write_manifest(args.clips, clips, scratch)
        listing = manifest.listing(path, domain.pddl)
        rows.append(measure("real clips", listing, scratch / "clips", domain, args.k))
    sample = scratch / "sample"
    smp.make_sample(sample, videos=args.sample_videos, seed=0)
    listing = source.ssv2_listing(
        ssv2.resolve_labels_dir(sample), ssv2.resolve_videos_dir(sample), [sample / "boxes"],
        domain,
    )  # fmt: skip
    rows.append(measure("generated sample", listing, scratch / "records", domain, args.k))
    print(f"records of the 20BN domain, K = {args.k} frames per phase\n")
    print("| source | written | record bytes per video | JPEG share | shard bytes per video "
          "| x 220,847 SSv2 videos | of the original's 773 GB |\n"
          "| --- | ---: | ---: | ---: | ---: | ---: | ---: |")  # fmt: skip
    for r in rows:
        n = max(r["written"], 1)
        per = r["record_bytes"] / n
        total = per * SSV2_VIDEOS
        print(f"| {r['source']} | {r['written']} of {r['videos']} | {per / 1e3:.1f} kB | "
              f"{r['frame_bytes'] / max(r['record_bytes'], 1):.0%} | "
              f"{r['shard_bytes'] / n / 1e3:.1f} kB | {total / 1e9:.1f} GB | "
              f"1/{ORIGINAL_BYTES / total:.0f} |")  # fmt: skip
    print(json.dumps({"k": args.k, "rows": rows}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
