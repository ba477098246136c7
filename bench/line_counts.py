"""Lines of product code (fusion, planner, demo) per package at git revisions, with the
ratio against the first: issue 24's measure.  The capabilities added after the base
(the live loop, the viewer and its session recording, XDF, spatial language, the answer
rule) are counted apart.

    python bench/line_counts.py [BASE [REV ...]]     (default: 76a2125 HEAD)
"""
from __future__ import annotations

import subprocess
import sys
from collections import Counter

PACKAGES = ("fusion", "planner", "demo")
NEW_CAPABILITIES = ("demo/live/", "demo/view/", "fusion/data/live_streams.py", "fusion/data/xdf.py",
                    "fusion/filter/spatial_language.py", "demo/loop/answer.py", "demo/cli/live.py",
                    "demo/cli/stream.py", "demo/cli/import_xdf.py", "demo/cli/view.py", "demo/loop/session_record.py")


def git(*args: str) -> str:
    return subprocess.run(["git", *args], capture_output=True, text=True, check=True).stdout


def counts(rev: str) -> tuple[Counter, Counter, list]:
    today, new, big = Counter(), Counter(), []
    for f in git("ls-tree", "-r", "--name-only", rev, *PACKAGES).split():
        if not f.endswith(".py"):
            continue
        n = len(git("show", f"{rev}:{f}").splitlines())
        (new if f.startswith(NEW_CAPABILITIES) else today)[f.split("/")[0]] += n
        if n > 500:
            big.append(f"{f} ({n})")
    return today, new, big


def main(revs: list[str]) -> None:
    revs = revs or ["76a2125", "HEAD"]
    base = None
    for rev in revs:
        today, new, big = counts(rev)
        total = sum(today.values())
        base = base or total
        per = ", ".join(f"{p} {today[p]}" for p in PACKAGES)
        print(f"{rev}: today's parts {total} ({per}; {total / base:.3f}x the first), "
              f"new capabilities {sum(new.values())}, modules over 500 lines: {', '.join(big) or 'none'}")


if __name__ == "__main__":
    main(sys.argv[1:])
