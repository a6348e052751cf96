"""Regenerate the target-loop library ``envs/data/targets.json`` (seeded, deterministic).

``python -m softventricle.scripts.make_targets [--out FILE] [--seed S]``

The generator is :mod:`softventricle.envs.target_library`; this is its command line.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

from softventricle.envs.target_library import build


def main(argv: list[str] | None = None) -> int:
    """Write the library (atomically)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "envs" / "data" / "targets.json"))
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    doc = build(args.seed)
    out = Path(args.out)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".part", dir=out.parent)
    with os.fdopen(fd, "w") as fh:
        json.dump(doc, fh, separators=(",", ":"))
    os.chmod(tmp, 0o644)
    os.replace(tmp, out)
    print(f"wrote {out}: " + ", ".join(f"{p} {len(s['train'])} train + {len(s['held_out'])} held-out"
                                      for p, s in doc["presets"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
