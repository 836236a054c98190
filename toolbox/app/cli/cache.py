"""``cache``: what the build cache holds, and removing the entries not used for a while."""

from __future__ import annotations

import argparse
import json
import time

from .arguments import _add_json

#: Each command's line in ``fivebar-smc --help`` (listed there without building its options).
HELP = {"cache": "the build cache: its size by kind; --prune DAYS drops entries unused that long"}


def _days(text: str) -> float:
    """``--prune DAYS``: a number of days >= 0 (:func:`~fivebar_smc.toolbox.storage.cache_usage.check_days`)."""
    from ...errors import InputError
    from ...storage.cache_usage import check_days

    try:
        return check_days(float(text))
    except (ValueError, InputError):
        raise argparse.ArgumentTypeError(
            f"{text!r}: needs a number of days >= 0 (e.g. 30)"
        ) from None


def _cmd_cache(args: argparse.Namespace) -> int:
    from ...errors import InputError
    from ...storage.cache import cache_root
    from ...storage.cache_usage import (
        DAY_S,
        by_kind,
        cache_entries,
        prune,
        size_text,
        summary_lines,
    )

    if args.dry_run and args.prune is None:
        raise InputError("--dry-run lists what --prune DAYS would remove: give --prune")
    root = cache_root()
    if args.prune is None:
        entries = cache_entries(root)
        if args.json:
            kinds = {kind: {"entries": len(group), "bytes": sum(e.size_bytes for e in group)}
                     for kind, group in by_kind(entries).items()}  # fmt: skip
            print(json.dumps({"root": str(root), "entries": len(entries),
                              "bytes": sum(e.size_bytes for e in entries), "by_kind": kinds}))  # fmt: skip
        else:
            print("\n".join(summary_lines(entries, root)))
        return 0
    gone = prune(args.prune, root=root, dry_run=args.dry_run)
    freed = sum(e.size_bytes for e in gone)
    if args.json:
        print(json.dumps({"root": str(root), "dry_run": args.dry_run, "unused_days": args.prune,
                          "removed": [e.path.name for e in gone], "bytes": freed}))  # fmt: skip
        return 0
    if args.dry_run:  # what would go, least recently used first
        now = time.time()
        for e in gone:
            print(f"  {e.path.name}  {size_text(e.size_bytes)}, last used "
                  f"{(now - e.last_used) / DAY_S:.1f} days ago")  # fmt: skip
    what = "would remove" if args.dry_run else "removed"
    which = "every entry" if args.prune == 0 else f"the entries unused for {args.prune:g} days"
    print(f"{what} {which}: {len(gone)} ({size_text(freed)}) from {root}; each is built again, "
          "from the same inputs, when next needed")  # fmt: skip
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Define ``cache`` on the subcommands ``sub``."""
    p = sub.add_parser("cache", help=HELP["cache"],
                       description="The build cache ($FIVEBAR_SMC_CACHE, else "
                                   "$XDG_CACHE_HOME/fivebar-smc, else ~/.cache/fivebar-smc) keeps "
                                   "every compiled loop, run plan and study result, keyed by its "
                                   "inputs. Only folders the cache published are counted or removed.")  # fmt: skip
    p.add_argument("--prune", type=_days, metavar="DAYS", default=None,
                   help="remove the entries not used in the last DAYS days (0: every entry)")  # fmt: skip
    p.add_argument("--dry-run", action="store_true",
                   help="with --prune: list what would go, remove nothing")  # fmt: skip
    _add_json(p)
    p.set_defaults(run=_cmd_cache, writes=())
