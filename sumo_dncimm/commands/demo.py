"""``sumo-dncimm demo``: the main job on embedded data, end to end.

1. generate a small highD-format recording set with SUMO (seeded; not the set the
   shipped model was trained on),
2. import it (validation, labels, rebuilt networks, routes, .sumocfg),
3. evaluate the shipped model offline on it,
4. replay one recording in SUMO with the DNC-IMM hook on every vehicle, score the
   prediction log against the recording's labels, and check it against offline.
"""
from __future__ import annotations

import time
from pathlib import Path

from highd_import.importer import import_recordings

from ..generator import format_stats, generate
from ..pretrained import pretrained_path
from ..progress import say
from .cosim import cosim_replay
from .evaluate import evaluate_model

DEMO_SEED = 2026  # the shipped model was trained on seeds 1.. (see README): this set is unseen
# SUMO's own drivers and exact positions, as the shipped model's training data (the
# generator's defaults add lane wander, abandoned manoeuvres and highD's sensor noise);
# the model-side decision on realistic demo data is the lead's.
DEMO_SET = dict(recordings=2, minutes=3.0, lanes="mixed", demand={"3": 3000.0, "2": 2000.0}, seed=DEMO_SEED,
                position_noise=0.0, lateral="sumo")
QUICK_SET = dict(recordings=1, minutes=1.0, lanes="3", demand={"3": 3000.0, "2": 2000.0}, seed=DEMO_SEED,
                 position_noise=0.0, lateral="sumo")


def run_demo(out: Path, quick: bool = False) -> int:
    t0 = time.perf_counter()
    out = Path(out)
    data, work, run = out / "data", out / "work", out / "run"
    spec = QUICK_SET if quick else DEMO_SET
    model = pretrained_path()
    say(f"[1/4] generating {spec['recordings']} recording(s) x {spec['minutes']:g} min with SUMO -> {data}")
    stats = generate(data, **spec)
    print(format_stats(stats))
    say(f"[2/4] importing -> {work}")
    for s in import_recordings(data, work):
        print(s.line())
    say(f"[3/4] offline evaluation of the shipped model ({model.name}) on all {spec['recordings']} recording(s)")
    evaluate_model(work, model, out / "offline-metrics.json", ",".join(sorted(p.name for p in work.iterdir()
                                                                               if (p / "road.json").exists())))
    rid = sorted(p.name for p in work.iterdir() if (p / "road.json").exists())[0]
    say(f"[4/4] replaying recording {rid} in SUMO with the DNC-IMM hook -> {run}")
    metrics = cosim_replay(work / rid, model, run, compare_offline=True)
    c = metrics.consistency
    say(f"demo finished in {time.perf_counter() - t0:.0f} s. Replay vs offline macro F1 |diff|: " +
        ", ".join(f"{h} s {v['abs_diff']:.4f}" for h, v in c["macro_f1"].items()))
    say(f"open the replay in sumo-gui: sumo-gui -c {(work / rid / f'{rid}.sumocfg').resolve()}")
    say(f"or watch the hook colour vehicles by intention: sumo-dncimm cosim {work / rid} --out {out / 'run-gui'} --gui")
    return 0

