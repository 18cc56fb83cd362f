"""The ``sumo-dncimm`` command line.

Every subcommand is a thin layer over a library function; heavy imports (torch,
libsumo) happen inside the handlers so that ``--help`` is instant. A user's mistake
(bad file, bad argument) ends with one line on stderr and exit code 2.
"""
from __future__ import annotations

import argparse
import errno
import sys
from pathlib import Path

from . import settings
from .common.errors import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_NO_SPACE, EXIT_OK, EXIT_RUNS_FAILED, InputError
from .generator.drivers import ABANDON_RATE, DEFAULT_LATERAL, WANDER_SD
from .sensor import POSITION_NOISE_SD

PROG = "sumo-dncimm"
# A 2+2 road at the demand that suits a 3+3 one is congested: by default it gets 2/3 of it.
DEMAND_2LANE_SHARE = 2.0 / 3.0
DEMO_DIR = Path("dncimm-demo")  # relative to the working directory
# From free flow through capacity into stop-and-go on highway3x3-bottleneck.
SWEEP_DEMANDS = (1000.0, 2000.0, 3000.0, 3500.0, 4000.0, 5000.0)  # [veh/h per carriageway]


# --- handlers --------------------------------------------------------------------
def cmd_import(args: argparse.Namespace) -> int:
    from highd_import.importer import import_recordings

    from .common.selection import discover_recordings, parse_selection

    from .progress import Progress

    total = len(parse_selection(args.recordings, discover_recordings(args.data)))

    def done(line: str) -> None:  # the recording's summary on stdout, the bar on stderr
        bar.write(line, sys.stdout)
        bar.update()

    with Progress(total, "import", "recordings") as bar:
        summaries = import_recordings(args.data, args.out, args.recordings, progress=done)
    print(f"imported {len(summaries)} recording(s) into {Path(args.out).resolve()}")
    return 0


def _option_value(check, text: str, option: str):
    """``check(text)``, or the InputError naming ``option`` (one line, exit 2)."""
    try:
        return check(text)
    except ValueError as exc:
        raise InputError(str(exc), column=option) from None


def _decision_option(args: argparse.Namespace):
    """The decision rule of ``--p-on`` / ``--confirm`` (None where neither is given), or the
    InputError naming the option (one line, exit 2)."""
    from .model.decision import decision_rule

    if args.p_on is None and args.confirm is None:
        return None

    def number(text, option, kind, what):
        if text is None:
            return None

        def parse(t):
            try:
                return kind(t)
            except ValueError:
                raise ValueError(f"{option} {t!r} is not a {what}") from None
        return _option_value(parse, text, option)

    p_on = number(args.p_on, "--p-on", float, "number")
    confirm = number(args.confirm, "--confirm", int, "whole number")
    # the range is checked option by option, so that the message names the one at fault
    _option_value(lambda _: decision_rule(confirm=confirm), None, "--confirm")
    return _option_value(lambda _: decision_rule(p_on=p_on, confirm=confirm), None, "--p-on")


def _decision_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--p-on", metavar="P_ON", help="decision rule behind dncimm.intention: declare a lane change "
                   f"at this posterior (default {settings.DECISION_P_ON}; higher: fewer false alarms, later)")
    p.add_argument("--confirm", metavar="FRAMES", help="decision rule: ... on this many frames in a row "
                   f"(default {settings.DECISION_CONFIRM_FRAMES})")


def cmd_generate(args: argparse.Namespace) -> int:
    from .generator import format_stats, generate
    from .generator.drivers import LateralOptions, check_abandon_rate, check_model, check_wander
    from .progress import Progress
    from .sensor import check_noise_sd

    noise = _option_value(check_noise_sd, args.position_noise, "--position-noise")
    lateral = LateralOptions(_option_value(check_model, args.lateral, "--lateral"),
                             _option_value(check_wander, args.wander, "--wander"),
                             _option_value(check_abandon_rate, args.abandon_rate, "--abandon-rate"))
    from .generator.core import MAX_RECORDINGS
    if args.first_id - 1 + args.recordings > MAX_RECORDINGS:
        raise InputError(f"--first-id {args.first_id} with --recordings {args.recordings} ends at recording "
                         f"{args.first_id - 1 + args.recordings}", column="--first-id",
                         expected=f"two-digit recording ids: the last at most {MAX_RECORDINGS}")
    if args.locations is not None:
        if args.lanes is not None or args.demand_2lane is not None:
            raise InputError("--locations chooses the roads: leave out --lanes and --demand-2lane",
                             column="--locations", expected="either --locations or --lanes")
        demand = args.demand  # None: each location's own demand range
        if args.locations == "highd" and args.first_id - 1 + args.recordings > 60:
            raise InputError(f"--recordings {args.recordings} from --first-id {args.first_id} with --locations highd",
                             column="--recordings",
                             expected="at most highD's 60 (recording k gets highD recording k's location)")
    else:
        base = args.demand if args.demand is not None else 3000.0
        demand = {"3": base, "2": args.demand_2lane if args.demand_2lane else base * DEMAND_2LANE_SHARE}
    with Progress(args.recordings, "generate", "recordings") as bar:
        stats = generate(Path(args.out), recordings=args.recordings, minutes=args.minutes,
                         lanes=args.lanes or "mixed", demand=demand, seed=args.seed, position_noise=noise,
                         locations=args.locations, traffic=args.traffic, lateral=lateral,
                         first_id=args.first_id, progress=lambda line: bar.update())
    print(format_stats(stats))
    print(f"wrote {len(stats)} highD-format recording(s) to {Path(args.out).resolve()}")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from .commands.train import train_model

    train_model(args.data, args.out, args.variant, args.epochs, args.seed, args.recordings,
                args.val, args.lk_ratio, average_last=args.average_last)
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from .commands.evaluate import evaluate_model

    evaluate_model(args.data, args.model, args.out, args.recordings, decision=_decision_option(args))
    if args.out:
        print(f"wrote {Path(args.out).resolve()}")
    return 0


def cmd_ablate(args: argparse.Namespace) -> int:
    from .commands.ablate import ablate

    if args.seeds:
        from .commands.ablate import ablate_seeds

        ablate_seeds(args.data, args.out, args.seeds, args.epochs, args.recordings, args.val, args.lk_ratio,
                     average_last=args.average_last)
    else:
        ablate(args.data, args.out, args.epochs, args.seed, args.recordings, args.val, args.lk_ratio,
               average_last=args.average_last)
    print(f"wrote {Path(args.out).resolve() / 'ablation.md'} and ablation.json")
    return 0


def cmd_robustness(args: argparse.Namespace) -> int:
    from .commands.robustness import parse_noise, robustness

    levels = parse_noise(args.noise)  # before anything is read or written
    robustness(args.data, args.model, levels, args.out, args.recordings, args.seed)
    print(f"wrote {Path(args.out).resolve()}/robustness.json, robustness.md, robustness-noise.png")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    if args.job:  # a local job dies with its reproduce: asked first, before the slow imports
        from .common.parent import follow_parent

        follow_parent()
    if args.job:  # one job of a run, started by reproduce itself
        from .commands.reproduce.jobs import run_job

        return run_job(args.out, args.job, args.threads)
    from .commands.reproduce import JobFailed, reproduce

    try:
        report = reproduce(args.data, args.out, args.split, args.recordings, args.workers, args.scheduler,
                           args.epochs, args.seed, args.lk_ratio, args.threads)
    except JobFailed as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return EXIT_RUNS_FAILED
    print(f"wrote {report}, report.html, results/tables.md and timings.md")
    return 0


def _demands(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a comma-separated list of numbers") from None
    if not values or any(v <= 0 for v in values):
        raise argparse.ArgumentTypeError("demands must be positive numbers, e.g. 1000,2000,3000")
    return values


def cmd_cosim(args: argparse.Namespace) -> int:
    from .commands.cosim import cosim_free, cosim_replay
    from .cosim.signals import stop_on_signals

    from .sensor import check_noise_sd

    noise = _option_value(check_noise_sd, args.position_noise, "--position-noise")
    decision = _decision_option(args)
    if args.fcd and args.parameters == "none":
        raise InputError("--fcd writes the dncimm.* parameters, --parameters none writes none", column="--parameters",
                         expected="headline or all with --fcd")
    with stop_on_signals():  # SIGTERM / SIGINT: the run closes its files truthfully, exit 143 / 130
        if args.free:
            if args.recording is not None:
                raise InputError("give either a recording folder or --free, not both", column="--free",
                                 expected="cosim WORK/XX ... or cosim --free --network NAME ...")
            cosim_free(args.network, args.demand, args.minutes, args.model, args.out, args.seed,
                       not args.no_sublane, args.log_format, args.gui, args.fcd, position_noise=noise,
                       parameters=args.parameters, decision=decision)
        else:
            if args.recording is None:
                raise InputError("no recording folder given", column="WORK/XX",
                                 expected="an imported recording folder, or --free for free traffic")
            cosim_replay(args.recording, args.model, args.out, args.log_format, args.gui, args.fcd,
                         args.compare_offline, args.neighbours, position_noise=noise, parameters=args.parameters,
                         decision=decision)
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from .commands.sweep import sweep
    from .cosim.signals import stop_on_signals

    with stop_on_signals():
        sweep(args.network, args.demands, args.minutes, args.model, args.out, args.seed, not args.no_sublane,
              resume=args.resume, warmup=args.warmup)
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from .commands.bench import run_bench

    only = (("contended",) if args.contended else ()) + (("scale",) if args.vehicles else ())
    run_bench(args.out, args.cache, args.quick, tuple(args.skip or ()), only, args.vehicles)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from .commands.demo import run_demo

    return run_demo(Path(args.out), quick=args.quick)


def cmd_plot(args: argparse.Namespace) -> int:
    from .commands.plot import plot_command

    for fig in plot_command(args.kind, args.args):
        print(f"wrote {fig.png} and {fig.svg.name}")
    return 0


def cmd_batch(args: argparse.Namespace) -> int:
    from .commands.batch import run_batch

    if args.workers is not None and args.scheduler:
        raise InputError("give either --workers or --scheduler, not both", column="--workers",
                         expected="--workers N (local processes) or --scheduler ADDRESS (a Dask cluster)")
    result = run_batch(args.spec, args.workers, args.scheduler, args.out)
    print(f"wrote {result.out / 'batch.csv'}, batch.md and report.html ({len(result.failed)} failed run(s))")
    return EXIT_RUNS_FAILED if result.failed else EXIT_OK


# --- argument types ----------------------------------------------------------------
def _whole_number(text: str, minimum: int, below: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a whole number") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"{value} {below}")
    return value


def _positive_int(text: str) -> int:
    return _whole_number(text, 1, "is not positive")


def _non_negative_int(text: str) -> int:
    return _whole_number(text, 0, "is negative")


def _minutes(text: str) -> float | str:
    return "highd" if text == "highd" else _positive_float(text)


def _locations(text: str) -> str:
    from .generator.locations import parse_locations

    try:
        parse_locations(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


MAX_SEEDS = 20  # [-] of one ablate --seeds run


def _seed_list(text: str) -> list[int]:
    """``0-2`` or ``0,1,5``: distinct non-negative seeds, in the order given."""
    seeds: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            first, last = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{text}' is not a list of seeds (e.g. 0-2 or 0,1,5)") from None
        if first < 0 or last < first:
            raise argparse.ArgumentTypeError(f"'{part.strip()}' is not a seed or a rising range of non-negative seeds")
        seeds.extend(range(first, last + 1))
    if len(set(seeds)) != len(seeds) or not 1 <= len(seeds) <= MAX_SEEDS:
        raise argparse.ArgumentTypeError(f"'{text}' must name 1-{MAX_SEEDS} distinct seeds")
    return seeds


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{value} is not positive")
    return value


def _training_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--epochs", type=_positive_int, default=settings.EPOCHS, help=f"training epochs (default {settings.EPOCHS})")
    p.add_argument("--seed", type=int, default=settings.SEED, help="seed of sampling, initialisation and batches")
    p.add_argument("--recordings", metavar="LIST", help="training recordings, e.g. 01-43")
    p.add_argument("--val", metavar="LIST", help="validation recordings, e.g. 44-48")
    p.add_argument("--lk-ratio", type=_positive_float, default=settings.TRAIN_LK_RATIO,
                   help="LK training samples per LC sample per recording and horizon, drawn across "
                   f"all lane-keeping frames (default {settings.TRAIN_LK_RATIO:g}; scoring always "
                   f"uses the published {settings.LK_RATIO:g})")
    p.add_argument("--average-last", type=_non_negative_int, default=settings.AVERAGE_LAST_EPOCHS, metavar="N",
                   help="keep the mean of the weights after each of the last N epochs (default "
                   f"{settings.AVERAGE_LAST_EPOCHS}; 0: the epoch best on validation, as the paper and the shipped "
                   "file)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG, description="Early lane-change intention recognition (DNC-IMM) for SUMO "
        "and highD: import, generate, train, evaluate, co-simulate.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("demo", help="the main job: generate, import and run on embedded data",
                       description="Generate a small highD-format recording set with SUMO, "
                       "import it and summarise it.")
    p.add_argument("--out", type=Path, default=DEMO_DIR, help=f"work folder (default ./{DEMO_DIR})")
    p.add_argument("--quick", action="store_true", help="smaller set, for tests")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("import", help="highD CSVs -> validated recording, labels, SUMO network and routes",
                       description="Read highD recordings (XX_recordingMeta.csv, XX_tracksMeta.csv, "
                       "XX_tracks.csv) from DATA, validate them and write per recording WORK/XX/ "
                       "with the rebuilt network, routes, .sumocfg, events.csv and the road-frame table.")
    p.add_argument("data", type=Path, metavar="DATA", help="folder with highD CSV files")
    p.add_argument("--out", type=Path, required=True, metavar="WORK", help="output folder")
    p.add_argument("--recordings", metavar="LIST", help="e.g. 01-05,09 (default: all in DATA)")
    p.set_defaults(func=cmd_import)

    p = sub.add_parser("generate", help="highD-format recordings from SUMO simulation",
                       description="Simulate traffic with SUMO's sublane model on the shipped 2+2 / 3+3 "
                       "highways or at highD's six locations (cross-sections drawn per recording within "
                       "highD's envelope, location 6 with its merging lane), free or congested, and record "
                       "the 420 m section at 25 Hz in highD's exact format.")
    p.add_argument("out", type=Path, metavar="OUT", help="output folder")
    p.add_argument("--recordings", type=_positive_int, default=3, metavar="N", help="how many recordings (default 3)")
    p.add_argument("--minutes", type=_minutes, default=5.0, metavar="M",
                   help="recorded minutes per recording, or 'highd': drawn over highD's 389-1251 s")
    p.add_argument("--lanes", choices=("2", "3", "mixed"), default=None,
                   help="lanes per carriageway of the shipped highways; mixed alternates 3+3 and 2+2 (default)")
    p.add_argument("--locations", type=_locations, metavar="LIST",
                   help="highD locations instead of --lanes: 1-6, 1,3,6, 6, mixed (drawn in proportion "
                   "to highD's recordings per location) or highd (recording k at highD recording k's location, "
                   "at most 60); lane widths, median, speed limit and truck share "
                   "drawn per recording within the location's envelope")
    p.add_argument("--traffic", choices=("free", "congested", "mixed"), default="free",
                   help="congested: a downstream bottleneck and a demand above it (queues, stop-and-go); "
                   "mixed: per recording, with the location's share of congested highD recordings")
    p.add_argument("--demand", type=_positive_float, default=None, metavar="VEH_PER_H",
                   help="vehicles per hour per carriageway (of a 3+3 road; default 3000, with --locations "
                   "each location's own range)")
    p.add_argument("--demand-2lane", type=_positive_float, metavar="VEH_PER_H",
                   help="vehicles per hour per carriageway of a 2+2 road (default 2/3 of --demand)")
    p.add_argument("--seed", type=int, default=settings.SEED, help="seed: the same seed gives the same files")
    p.add_argument("--first-id", type=_positive_int, default=1, metavar="K",
                   help="number the recordings K, K+1, ... (default 1): a second run adds recordings "
                   "of other settings to the same folder")
    p.add_argument("--position-noise", default=str(POSITION_NOISE_SD), metavar="SD",
                   help=f"sd [m] of the sensor's independent Gaussian error on the written x and y of every "
                   f"frame (default {POSITION_NOISE_SD}: highD's error, typically below 10 cm; 0: exact "
                   "positions). Velocities, laneId, neighbours and gaps stay from the true motion")
    p.add_argument("--lateral", default=DEFAULT_LATERAL, metavar="MODEL",
                   help="drivers' lateral behaviour: sublane (default: SUMO's sublane model with 4-8 s "
                   "manoeuvres, lane wander and abandoned manoeuvres), synthetic (SUMO's LC2013 traffic, our "
                   "min-jerk lane changes, wander and excursions: a second driver model), mobil (the same with "
                   "MOBIL deciding the lane changes instead of LC2013: a third), or sumo (SUMO's "
                   "own drivers as in earlier versions; with --position-noise 0 their files byte for byte)")
    p.add_argument("--wander", default=str(WANDER_SD), metavar="SD",
                   help=f"lane wander in lane keeping [m], each driver's drawn around it (default {WANDER_SD}; "
                   "sublane: SUMO's lcSigma, synthetic: sd of our wander; 0: none)")
    p.add_argument("--abandon-rate", default=str(ABANDON_RATE), metavar="PER_H",
                   help=f"abandoned manoeuvres per vehicle-hour of lane keeping (default {ABANDON_RATE}; 0: none)")
    p.set_defaults(func=cmd_generate)

    variants = ("full", "likelihood-only", "transition-only", "no-neural", "direct")
    p = sub.add_parser("train", help="train a DNC-IMM (or an ablation variant) on recordings",
                       description="Train the calibration network through the unrolled IMM on LC/LK "
                       "samples of DATA (raw highD folder or import output). Without --recordings/--val "
                       "the recordings are split 43/5/12 (train/validation/test) by proportion.")
    p.add_argument("data", type=Path, metavar="DATA")
    p.add_argument("--out", type=Path, required=True, metavar="MODEL", help="model file to write (.pt)")
    p.add_argument("--variant", choices=variants, default="full",
                   help="full DNC-IMM, an ablation, or the direct classifier baseline")
    _training_options(p)
    p.set_defaults(func=cmd_train)

    train_lk_ratio = p.get_default("lk_ratio")

    p = sub.add_parser("reproduce", help="the paper's experiment on a highD folder: import, split, train the five "
                       "models, evaluate at 1/2/3 s, tables, figures, report",
                       description="From the released highD folder: validate and import every recording, split "
                       "them, train DNC-IMM, its three ablation variants and a direct classifier, evaluate all "
                       "at 1, 2 and 3 s on the test recordings, and write the paper-style tables, figures, "
                       "report.md / report.html and the commands and versions that made them. A rerun on the "
                       "same DIR resumes: finished stages are not redone.")
    p.add_argument("data", type=Path, metavar="DATA", help="folder of highD CSV files (XX_tracks.csv, ...)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder (resumed when it holds a run)")
    p.add_argument("--split", default="paper", metavar="SPLIT",
                   help="paper (43/5/12 by recording, seeded; the default), mozaffari (01-50/51-55/56-60), location "
                   "(whole locations: train 1,4,5 / validation 2 / test 3,6), location:TRAIN/VAL/TEST (location ids), "
                   "or recordings:TRAIN/VAL/TEST (e.g. recordings:01-43/44-48/49-60)")
    p.add_argument("--recordings", metavar="LIST", help="use only these recordings of DATA, e.g. 01-20 (default: all)")
    p.add_argument("--workers", type=_positive_int, metavar="N", help="local processes at a time (default: the CPUs)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run the jobs on a Dask cluster, e.g. tcp://10.0.0.5:8786 "
                   "(DIR and DATA on a filesystem the workers share)")
    p.add_argument("--epochs", type=_positive_int, default=settings.EPOCHS,
                   help=f"training epochs (default {settings.EPOCHS})")
    p.add_argument("--seed", type=int, default=settings.SEED, help="seed of the split, sampling and training")
    p.add_argument("--lk-ratio", type=_positive_float, default=train_lk_ratio,
                   help=f"LK training samples per LC sample (default {train_lk_ratio:g}, as train's)")
    p.add_argument("--threads", type=_positive_int, default=1,
                   help="torch threads per job (default 1: on a shared machine more threads per process are "
                   "slower; give processes with --workers instead)")
    p.add_argument("--job", help=argparse.SUPPRESS)  # one job of a run (what reproduce starts)
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("evaluate", help="score a model on test recordings (F1 at 1/2/3 s, ...)",
                       description="Run the model over every track of the test recordings exactly as "
                       "co-simulation does and score it against the lane-crossing labels.")
    p.add_argument("data", type=Path, metavar="DATA")
    p.add_argument("--model", type=Path, required=True, metavar="MODEL", help="model file written by train")
    p.add_argument("--out", type=Path, metavar="METRICS_JSON", help="metrics file to write")
    p.add_argument("--recordings", metavar="LIST", help="default: the model's test split")
    _decision_arguments(p)
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("robustness", help="macro F1 and false alarms per hour against position noise",
                       description="Run a model on recordings with Gaussian position noise added before the "
                       "features, once per level, and write robustness.json, robustness.md and a figure.")
    p.add_argument("data", type=Path, metavar="DATA", help="highD CSV folder or import output")
    p.add_argument("--model", type=Path, help="model file (default: the shipped model)")
    p.add_argument("--noise", default="0,0.01,0.03,0.05", metavar="LIST",
                   help="noise levels [m], sd per axis and frame (default 0,0.01,0.03,0.05)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--recordings", metavar="LIST", help="recordings to score (default: those the model has not seen)")
    p.add_argument("--seed", type=int, default=0, help="seed of the added noise")
    p.set_defaults(func=cmd_robustness)

    p = sub.add_parser("ablate", help="train and score the four variants and a direct classifier",
                       description="Train DNC-IMM, Likelihood-only, Transition-only, No Neural IMM and "
                       "a direct classifier on one split; write ablation.md / ablation.json.")
    p.add_argument("data", type=Path, metavar="DATA")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="models, metrics and the ablation table")
    _training_options(p)
    p.add_argument("--seeds", type=_seed_list, metavar="LIST",
                   help="run the ablation once per seed (e.g. 0-2 or 0,1,5; replaces --seed) and write the mean, "
                   "the range and in how many seeds the paper's order holds")
    p.set_defaults(func=cmd_ablate)

    p = sub.add_parser("cosim", help="run DNC-IMM inside SUMO: replay a recording or free traffic",
                       description="Replay an imported recording exactly (each track on its recorded "
                       "trajectory) or run SUMO's own drivers (--free), with the DNC-IMM step hook on "
                       "every vehicle every 40 ms; writes the prediction log, run.json, faults.csv and "
                       "metrics.json (scored against events.csv or the crossings observed).")
    p.add_argument("recording", nargs="?", type=Path, metavar="WORK/XX", help="an imported recording folder")
    p.add_argument("--model", type=Path, help="model file (default: the shipped model)")
    p.add_argument("--out", type=Path, required=True, metavar="RUN", help="run folder (log, run.json, metrics.json)")
    p.add_argument("--free", action="store_true", help="free traffic instead of a replay")
    p.add_argument("--network", default="highway3x3", help="free mode: a network of networks/ (name or path)")
    p.add_argument("--demand", type=_positive_float, default=3000.0, metavar="VEH_PER_H",
                   help="free mode: vehicles per hour per carriageway")
    p.add_argument("--minutes", type=_positive_float, default=5.0, help="free mode: minutes after warm-up")
    p.add_argument("--seed", type=int, default=settings.SEED, help="free mode: SUMO and demand seed")
    p.add_argument("--no-sublane", action="store_true", help="free mode: SUMO's plain lane-change model")
    p.add_argument("--log-format", choices=("parquet", "csv"), default="parquet", help="prediction log format")
    p.add_argument("--gui", action="store_true", help="watch in sumo-gui (TraCI), vehicles coloured by intention")
    p.add_argument("--fcd", action="store_true", help="also write SUMO's FCD output with the dncimm.* parameters")
    p.add_argument("--parameters", choices=("all", "headline", "none"), default="all",
                   help="dncimm.* parameters written onto the vehicles: every horizon and the headline (all, the "
                   "default), the headline's four (headline: a quarter of the calls), or none (the log has them all)")
    p.add_argument("--compare-offline", action="store_true",
                   help="replay: also evaluate offline and report the differences")
    p.add_argument("--position-noise", default="0", metavar="SD",
                   help="sd [m] of the sensor model applied to the positions the hook reads (default 0: "
                   f"off; {POSITION_NOISE_SD} stands for a tracker like highD's)")
    p.add_argument("--neighbours", choices=("geometry", "sumo"), default="geometry",
                   help="neighbour search: by geometry (exact on straight highways) or SUMO's getLeader/getNeighbors")
    _decision_arguments(p)
    p.set_defaults(func=cmd_cosim)

    p = sub.add_parser("sweep", help="free traffic at several demands: table and plot against density",
                       description="One free co-simulation per demand; writes sweep.csv, sweep.md and sweep.png.")
    p.add_argument("--demands", type=_demands, default=list(SWEEP_DEMANDS), metavar="LIST",
                   help="comma-separated demands [veh/h per carriageway] (default "
                   + ",".join(f"{d:g}" for d in SWEEP_DEMANDS) + ": free flow to stop-and-go on the default network)")
    p.add_argument("--network", default="highway3x3-bottleneck",
                   help="a network of networks/ by name or path (default highway3x3-bottleneck: highway3x3 whose "
                   "outer lane zips into its neighbour 150 m after the section, 90 km/h there; jams form above "
                   "its capacity)")
    p.add_argument("--minutes", type=_positive_float, default=5.0, help="simulated minutes per demand, after warm-up")
    p.add_argument("--model", type=Path, help="model file (default: the shipped model)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="one run folder per demand, and the sweep files")
    p.add_argument("--seed", type=int, default=settings.SEED, help="SUMO and demand seed")
    p.add_argument("--no-sublane", action="store_true", help="SUMO's plain lane-change model instead of sublane")
    p.add_argument("--warmup", type=_positive_float, default=None, metavar="S",
                   help="seconds of SUMO alone before each run is scored (default 420 on a network with a "
                   "bottleneck, so that a queue covers the section; 120 otherwise)")
    p.add_argument("--resume", action="store_true",
                   help="read the demands already run in DIR with the same settings instead of running them again")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("bench", help="speed and memory benchmark, ratios measured in one run",
                       description="SUMO alone vs with the hook (50/150/300 vehicles, sublane and plain), "
                       "the bank per vehicle-step vs a FilterPy loop, import/evaluate/replay of a "
                       "highD-size recording (time, peak memory, x real time), training time.")
    p.add_argument("--out", type=Path, default=Path("dncimm-bench"), help="writes bench.json and bench.md")
    p.add_argument("--cache", type=Path, help="where the generated highD-size recording is kept")
    p.add_argument("--quick", action="store_true", help="tiny sizes, to check that it runs")
    p.add_argument("--skip", nargs="*", choices=("sumo", "io", "contended", "scale", "bank", "highd", "train"),
                   help="parts to leave out")
    p.add_argument("--contended", action="store_true",
                   help="only the hook with a CPU-bound process on the other core vs without (300 vehicles)")
    p.add_argument("--vehicles", type=_positive_int, metavar="N",
                   help="only the scale part, with N vehicles (the full bench: 10,000) on a long highway")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("plot", help="figures (PNG + SVG) from runs, evaluations, ablations and sweeps",
                       description="Draw one figure kind: modes, ablation, calibration, confusion, sweep, or "
                       "all (every figure of a demo output folder). 'sumo-dncimm plot KIND --help' lists a "
                       "kind's arguments. Representative vehicles are chosen by the rules stated in each "
                       "figure's caption (and its .json sidecar).")
    p.add_argument("kind", metavar="KIND", help="modes | ablation | calibration | confusion | sweep | all")
    p.add_argument("args", nargs=argparse.REMAINDER, metavar="...", help="the kind's arguments")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("batch", help="many replays / free runs from a TOML spec, local processes or a Dask cluster",
                       description="Expand SPEC.toml (recordings x networks x demands x seeds x models; see "
                       "docs/batch-example.toml) into co-simulation runs, each its own process; retry a failed "
                       "run once; merge the results into batch.csv, batch.md and report.html. Exit code 1 if a "
                       "run failed after its retries.")
    p.add_argument("spec", type=Path, metavar="SPEC.toml")
    p.add_argument("--workers", type=_positive_int, metavar="N",
                   help="local processes at a time (default: the number of CPUs)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a Dask distributed cluster instead, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--out", type=Path, metavar="DIR", help="output folder (default: the spec's [batch] out)")
    p.set_defaults(func=cmd_batch)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT):
            raise
        # Not a bug and not bad input: one line, and the way on (every writer writes under a
        # temporary name and renames, so nothing half-written is taken for a result).
        where = f" writing {exc.filename}" if exc.filename else ""
        print(f"{PROG}: error: no space left on the device{where}: free some space, then run the "
              "same command again (reproduce resumes where it stopped)", file=sys.stderr)
        return EXIT_NO_SPACE
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM / SIGINT caught by cosim.signals
        name = getattr(exc, "signal", None)
        print(f"{PROG}: interrupted" + (f" ({name})" if name else ""), file=sys.stderr)
        return getattr(exc, "exit_code", EXIT_INTERRUPTED)


if __name__ == "__main__":
    sys.exit(main())
