"""Read every record of every shard of a records folder and list the broken shards.

    python -m data_prep.check_records DIR

Exit status 0 when every shard reads whole, 1 when some are broken (each listed with its
first unreadable record and how to repair it), 2 when DIR holds no records.
"""

from __future__ import annotations

import argparse
import sys

from gp_jax.data import records


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m data_prep.check_records",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("data_dir", help="a build_shards output folder")
    args = ap.parse_args(argv)
    try:
        checked, broken = records.check_shards(args.data_dir)
    except records.RecordError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not checked:
        print(f"error: {args.data_dir}: no shards (not a build_shards output)", file=sys.stderr)
        return 2
    print(f"{checked} shards checked, {len(broken)} broken")
    for b in broken:
        print(f"broken: {b.path}: {b.why} (first bad record {b.record})")
    if broken:
        print(
            "repair: delete each broken shard and run the same build_shards command again "
            "with --resume, which rewrites missing shards"
        )
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
