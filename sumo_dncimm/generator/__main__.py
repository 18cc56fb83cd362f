"""``python -m sumo_dncimm.generator OUT``: highD-format recordings from SUMO."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..sensor import POSITION_NOISE_SD, check_noise_sd
from .core import generate
from .drivers import ABANDON_RATE, DEFAULT_LATERAL, LATERAL_MODELS, WANDER_SD, LateralOptions
from .stats import format_stats


def main(argv: list[str] | None = None) -> int:
    """Command line of the generator; prints the figures of every recording."""
    p = argparse.ArgumentParser(prog="python -m sumo_dncimm.generator",
                                description="Generate highD-format recordings by SUMO free simulation.")
    p.add_argument("out", type=Path, help="output folder")
    p.add_argument("--recordings", type=int, default=1)
    p.add_argument("--minutes", default="5.0", help="recorded minutes per recording, or 'highd'")
    p.add_argument("--lanes", choices=("2", "3", "mixed"), default="mixed")
    p.add_argument("--locations", default=None, help="highD locations instead of --lanes: 1-6, 6, mixed")
    p.add_argument("--traffic", choices=("free", "congested", "mixed"), default="free")
    p.add_argument("--demand", type=float, default=None,
                   help="vehicles per hour per carriageway (default 3000; with --locations their own)")
    p.add_argument("--demand-2lane", type=float, default=None, metavar="VEH_PER_H",
                   help="demand of 2+2 recordings when it should differ from --demand")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=None, help="parallel processes (default: CPUs)")
    p.add_argument("--position-noise", default=str(POSITION_NOISE_SD), metavar="SD",
                   help=f"sd [m] of the sensor's Gaussian position error per frame (default {POSITION_NOISE_SD})")
    p.add_argument("--lateral", default=DEFAULT_LATERAL, help=f"one of {', '.join(LATERAL_MODELS)}")
    p.add_argument("--wander", default=str(WANDER_SD), help=f"lane wander [m] (default {WANDER_SD})")
    p.add_argument("--abandon-rate", default=str(ABANDON_RATE),
                   help=f"abandoned manoeuvres per vehicle-hour (default {ABANDON_RATE})")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    try:
        minutes = args.minutes if args.minutes == "highd" else float(args.minutes)
        demand = args.demand
        if args.locations is None:
            demand = 3000.0 if demand is None else demand
            demand = demand if args.demand_2lane is None else {"2": args.demand_2lane, "3": demand}
        noise = check_noise_sd(args.position_noise)
        lateral = LateralOptions(args.lateral, args.wander, args.abandon_rate).checked()
        stats = generate(args.out, recordings=args.recordings, minutes=minutes, lanes=args.lanes,
                         demand=demand, seed=args.seed, workers=args.workers, position_noise=noise,
                         locations=args.locations, traffic=args.traffic, lateral=lateral,
                         progress=lambda line: print(line, file=sys.stderr, flush=True))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(format_stats(stats))
    print(f"wrote {len(stats)} recording(s) to {args.out.resolve()} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
