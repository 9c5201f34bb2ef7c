"""Check a records folder whole and list what is broken.

    python -m data_prep.check_records DIR

Reads dataset_info.json, features.json and metadata.json (present, UTF-8 JSON, entries of
the right kind, describing each other and this version's record format) and every record of
every shard: each must read, parse with features.json and carry metadata.json's domain hash
(a shard of another domain is listed). Exit status 0 when all is well, 1 when something is
broken (each file listed with why, its first bad record and how to repair it), 2 when DIR
holds no records.
"""

from __future__ import annotations

import argparse
import sys

from gp_jax.data import records

SHARD_REPAIR = (
    "delete each broken shard and run the same build_shards command again with --resume, "
    "which rewrites missing shards"
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m data_prep.check_records",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("data_dir", help="a build_shards output folder")
    args = ap.parse_args(argv)
    try:
        check = records.check_folder(args.data_dir)
    except records.RecordError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not check.shards:
        print(f"error: {args.data_dir}: no shards (not a build_shards output)", file=sys.stderr)
        return 2
    if not check.records and not check.broken_shards:
        print(
            f"error: {args.data_dir}: every shard is empty, no records to check (the build "
            "wrote no examples; see build_report.json there)",
            file=sys.stderr,
        )
        return 2
    files, shards = check.broken_files, check.broken_shards
    print(
        f"{check.shards} shards checked, {len(shards)} broken; "
        f"{len(records.METADATA_FILES)} metadata files checked, {len(files)} broken"
    )
    for f in files:
        print(f"broken: {f.path}: {f.why}")
    for b in shards:
        print(f"broken: {b.path}: {b.why} (first bad record {b.record})")
    repairs = [f.repair for f in files] + ([SHARD_REPAIR] if shards else [])
    for repair in dict.fromkeys(repairs):  # each once, in order
        print(f"repair: {repair}")
    return 1 if files or shards else 0


if __name__ == "__main__":
    sys.exit(main())
