"""Benchmark of ``hato collect``: recorded episodes per minute with one and with two record graphs.

Each case collects the same seeds of one task into a fresh folder (lockstep clock, cameras at
240x320, successful and failed episodes kept alike so that every episode counts), timing the
whole command: graph start-up, episodes and bag writing. The two cases run one after the other
in this process, under the same conditions.

Last line: {"task", "episodes", "episodes_per_min_k1", "episodes_per_min_k2", "speedup",
"successes_k1", "successes_k2"}.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="slippery_handover")
    ap.add_argument("--episodes", type=int, default=4)
    args = ap.parse_args()
    from hato.collect import collect

    rates, ok = {}, {}
    with tempfile.TemporaryDirectory(prefix="hato-bench-collect-") as tmp:
        for k in (1, 2):
            s = collect(args.task, args.episodes, Path(tmp) / f"k{k}", jobs=k, keep="all",
                        progress=False)
            rates[k] = 60.0 * s["episodes"] / s["seconds"]
            ok[k] = s["successes"]
            print(f"K={k}: {s['episodes']} episodes in {s['seconds']:.0f} s = "
                  f"{rates[k]:.2f} episodes/min, {s['successes']} successful", flush=True)
    print(json.dumps({"task": args.task, "episodes": args.episodes,
                      "episodes_per_min_k1": round(rates[1], 2),
                      "episodes_per_min_k2": round(rates[2], 2),
                      "speedup": round(rates[2] / rates[1], 2),
                      "successes_k1": ok[1], "successes_k2": ok[2]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
