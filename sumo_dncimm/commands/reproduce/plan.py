"""What a reproduction is: the recordings, the split, the options, and where each
output lives in ``DIR``.

Everything here is decided from DATA's file names and meta files (``recordingMeta``:
cheap) before ``DIR`` is touched, so that a bad ``--split`` or a recording the split
names but DATA lacks stops with one line and leaves ``DIR`` as it was. The plan is
written to ``DIR/reproduce.json`` once; a later run on the same ``DIR`` must make the
same plan (same DATA, recordings, split and options) or is refused: its stages would
not be the ones already there.

The splits (``--split``):

* ``paper``: by recording in the paper's proportions 43 / 5 / 12, drawn with the
  project's seeded :func:`~sumo_dncimm.training.split.split_recordings` (the paper does
  not list its recordings; the chosen ones are written into every output). On fewer
  recordings: the same proportions of what is there (at least one each).
* ``mozaffari``: 01-50 / 51-55 / 56-60 (Mozaffari et al.), of those in DATA; a part left
  without recordings is an error.
* ``location``: whole locations held out, by each recording's ``locationId``
  (highD: 1 = 11-14 and 25-57, 2 = 01-03, 3 = 04-06, 4 = 07-10, 5 = 15-24, 6 = 58-60).
  By default train on locations 1, 4, 5 (51 recordings: 3+3 and 2+2 roads), validate on
  2 (3, a 2+2 road), test on 3 and 6 (6: 3+3 with a 2 m median at 130 km/h, and the
  4+3 road with its merging lane), so no test road was seen in training;
  ``location:T/V/E`` chooses (comma-separated location ids, e.g. ``location:1,2,4/5/3,6``).
* ``recordings:TRAIN/VAL/TEST``: explicit selections, e.g. ``recordings:01-43/44-48/49-60``.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

from ... import settings
from ...common.errors import InputError
from ...common.selection import parse_selection
from ...common.version import __version__
from ...sources.recording import available as recording_folder
from ...sources.recording import fingerprint
from ...training.split import split_recordings
from highd_import.columns import RECORDING_META_FILE, TRACKS_FILE, TRACKS_META_FILE
from highd_import.reader import read_recording_meta

FORMAT = "sumo-dncimm reproduce 1"
# DNC-IMM, the three ablation variants (model.dncimm.VARIANTS, tested equal), the direct classifier:
# spelled out so that a job importing the plan does not load torch (~250 MB resident)
MODELS = ("full", "likelihood-only", "transition-only", "no-neural", "direct")
MOZAFFARI = ((1, 50), (51, 55), (56, 60))  # train / validation / test recording numbers
LOCATION_DEFAULT = ((1, 4, 5), (2,), (3, 6))  # train / validation / test locations
PARTS = ("train", "val", "test")
PART_NAMES = {"train": "training", "val": "validation", "test": "test"}
SPLIT_EXPECTED = ("paper, mozaffari, location, location:TRAIN/VAL/TEST (location ids, e.g. location:1,4,5/2/3,6) "
                  "or recordings:TRAIN/VAL/TEST (e.g. recordings:01-43/44-48/49-60)")


@dataclass(frozen=True)
class Split:
    """Train / validation / test recording ids and how they were chosen."""

    spec: str  # as given, e.g. "paper" or "recordings:01-43/44-48/49-60"
    train: list[str]
    val: list[str]
    test: list[str]
    rule: str  # one sentence: how the ids were chosen

    def as_dict(self) -> dict:
        return {"spec": self.spec, "train": self.train, "val": self.val, "test": self.test, "rule": self.rule}


def _ordered(ids) -> list[str]:
    return sorted(ids, key=lambda r: (len(r), r))


def _nonempty(spec: str, parts: dict[str, list[str]], why: str) -> None:
    for part in PARTS:
        if not parts[part]:
            raise InputError(f"split '{spec}' leaves the {PART_NAMES[part]} set empty ({why})", column="--split",
                             expected="a split with recordings in training, validation and test")


def _location_ids(text: str, spec: str) -> list[int]:
    out = []
    for item in text.split(","):
        item = item.strip()
        if not re.fullmatch(r"[1-9]\d*", item):
            raise InputError(f"'{item}' in split '{spec}' is not a location id", column="--split",
                             expected="location ids (highD: 1-6), e.g. location:1,4,5/2/3,6")
        out.append(int(item))
    return out


def parse_split(spec: str, ids: list[str], locations: dict[str, int], seed: int) -> Split:
    """The split ``spec`` of recordings ``ids`` (``locations``: each one's locationId)."""
    spec = spec.strip()
    name, _, arg = spec.partition(":")
    if name == "paper" and not arg:
        if len(ids) < 3:
            raise InputError(f"split 'paper' needs at least 3 recordings, DATA has {len(ids)}", column="--split",
                             expected="3 or more recordings (43 / 5 / 12 of highD's 60)")
        tr, va, te = split_recordings(ids, settings.SPLIT, seed)
        n = "/".join(str(p) for p in settings.SPLIT)
        return Split(spec, tr, va, te, f"by recording, {n} proportions of the {len(ids)} recordings, "
                     f"drawn with seed {seed} (sumo_dncimm.training.split.split_recordings)")
    if name == "mozaffari" and not arg:
        parts = {p: [r for r in ids if lo <= int(r) <= hi] for p, (lo, hi) in zip(PARTS, MOZAFFARI)}
        have = ", ".join(ids) if len(ids) <= 12 else f"{len(ids)} recordings"
        _nonempty(spec, parts, f"of 01-50 / 51-55 / 56-60 DATA has {have}")
        return Split(spec, *(parts[p] for p in PARTS), "by recording number: 01-50 / 51-55 / 56-60 "
                     "(Mozaffari et al.), those in DATA")
    if name == "location":
        if arg:
            groups = arg.split("/")
            if len(groups) != 3:
                raise InputError(f"split '{spec}' has {len(groups)} part(s)", column="--split",
                                 expected="three lists of location ids: location:TRAIN/VAL/TEST")
            locs = tuple(tuple(_location_ids(g, spec)) for g in groups)
        else:
            locs = LOCATION_DEFAULT
        seen: dict[int, str] = {}
        for part, group in zip(PARTS, locs):
            for k in group:
                if k in seen:
                    raise InputError(f"location {k} is in both the {PART_NAMES[seen[k]]} and the "
                                     f"{PART_NAMES[part]} set of split '{spec}'", column="--split",
                                     expected="each location in one part at most")
                seen[k] = part
        parts = {p: [r for r in ids if locations[r] in group] for p, group in zip(PARTS, locs)}
        have = sorted(set(locations[r] for r in ids))
        _nonempty(spec, parts, f"locations {' / '.join(','.join(map(str, g)) for g in locs)}; DATA's recordings "
                  f"are at location(s) {', '.join(map(str, have))}")
        return Split(spec, *(parts[p] for p in PARTS), "whole locations held out (recordingMeta locationId): "
                     f"train {','.join(map(str, locs[0]))}, validation {','.join(map(str, locs[1]))}, "
                     f"test {','.join(map(str, locs[2]))}")
    if name == "recordings" and arg:
        groups = arg.split("/")
        if len(groups) != 3:
            raise InputError(f"split '{spec}' has {len(groups)} part(s)", column="--split",
                             expected="three recording selections: recordings:TRAIN/VAL/TEST")
        parts = {}
        for part, text in zip(PARTS, groups):
            parts[part] = parse_selection(text, ids, "--split") if text.strip() else []
        _nonempty(spec, parts, "an empty selection")
        for a, b in (("train", "val"), ("train", "test"), ("val", "test")):
            both = sorted(set(parts[a]) & set(parts[b]))
            if both:
                raise InputError(f"recording(s) {', '.join(both)} in both the {PART_NAMES[a]} and the "
                                 f"{PART_NAMES[b]} set", column="--split", expected="separate sets")
        return Split(spec, *(_ordered(parts[p]) for p in PARTS), "recordings chosen explicitly")
    raise InputError(f"unknown split '{spec}'", column="--split", expected=SPLIT_EXPECTED)


def check_files(data: Path, ids: list[str]) -> None:
    """Every file of every recording is there (before anything is read or written)."""
    for rid in ids:
        for template in (RECORDING_META_FILE, TRACKS_META_FILE, TRACKS_FILE):
            path = Path(data) / template.format(rid=rid)
            if not path.is_file():
                raise InputError("missing", file=path, expected="all three files of every recording "
                                 "(XX_recordingMeta.csv, XX_tracksMeta.csv, XX_tracks.csv)")


def make_plan(data: Path, split: str, recordings: str | None, epochs: int, seed: int, lk_ratio: float) -> dict:
    """The plan of a reproduction (see the module docstring): checks DATA and the split."""
    data = Path(data)
    if not data.exists():
        raise InputError("not found", file=data, expected="the folder of the released highD files (CSV)")
    kind, available = recording_folder(data)
    if kind != "raw":
        raise InputError("holds imported recordings", file=data,
                         expected="the folder of the released highD CSV files (reproduce imports them itself)")
    ids = parse_selection(recordings, available, "--recordings")
    check_files(data, ids)
    metas = {rid: read_recording_meta(data / RECORDING_META_FILE.format(rid=rid)) for rid in ids}
    locations = {rid: int(m["locationId"]) for rid, m in metas.items()}
    chosen = parse_split(split, ids, locations, seed)
    used = set(chosen.train) | set(chosen.val) | set(chosen.test)
    return {"format": FORMAT, "version": __version__, "data": str(data.resolve()),
            "recordings": {rid: fingerprint(data, rid) for rid in ids if rid in used},
            "locations": {rid: locations[rid] for rid in ids if rid in used},
            "unused": [rid for rid in ids if rid not in used],
            "split": chosen.as_dict(),
            "options": {"epochs": int(epochs), "seed": int(seed), "lk_ratio": float(lk_ratio),
                        "models": list(MODELS)}}


IDENTITY_KEYS = ("data", "recordings", "split", "options")


def compare_plan(old: dict, new: dict, path: Path) -> None:
    """Refuse a plan that differs from the one ``DIR`` was made with (one line)."""
    if old.get("format") != FORMAT:
        raise InputError("not a reproduce plan of this version", file=path,
                         expected=f"a folder made by this version's reproduce ({FORMAT}), or a new --out folder")
    for key in IDENTITY_KEYS:
        if old.get(key) == new.get(key):
            continue
        if key == "split":
            what = f"split '{old['split']['spec']}' (test {','.join(old['split']['test'])}), asked " \
                   f"'{new['split']['spec']}' (test {','.join(new['split']['test'])})"
        elif key == "recordings":
            a, b = old.get(key, {}), new.get(key, {})
            gone, added = sorted(set(a) - set(b)), sorted(set(b) - set(a))
            changed = sorted(r for r in set(a) & set(b) if a[r] != b[r])
            what = "recordings " + "; ".join(x for x in (
                f"{', '.join(gone)} no longer used" if gone else "", f"{', '.join(added)} added" if added else "",
                f"{', '.join(changed)} changed (meta data)" if changed else "") if x)
        elif key == "options":
            diff = [f"{k} {old[key].get(k)} -> {new[key].get(k)}" for k in sorted(set(old[key]) | set(new[key]))
                    if old[key].get(k) != new[key].get(k)]
            what = "options " + ", ".join(diff)
        else:
            what = f"DATA {old.get(key)}, asked {new.get(key)}"
        raise InputError(f"this folder holds a reproduction with other inputs: {what}", file=path,
                         expected="the same DATA, --recordings, --split, --seed, --epochs and --lk-ratio to resume, "
                         "or a new --out folder")


class Layout:
    """Where everything lives in ``DIR``."""

    def __init__(self, out: Path):
        self.out = Path(out)
        self.plan = self.out / "reproduce.json"
        self.work = self.out / "work"  # the import output, one folder per recording
        self.windows = self.out / "windows"  # training windows, one part per recording
        self.models = self.out / "models"
        self.eval = self.out / "eval"  # per model and test recording: posteriors and metrics
        self.results = self.out / "results"
        self.jobs = self.out / "jobs"  # per job: its log and, once finished, done.json
        self.stage_log = self.out / "stages.log"
        self.lock = self.out / ".lock"

    def job_dir(self, name: str) -> Path:
        return self.jobs / name

    def done_file(self, name: str) -> Path:
        return self.jobs / name / DONE

    def is_done(self, name: str) -> bool:
        return self.done_file(name).exists()

    def model(self, variant: str) -> Path:
        return self.models / f"{variant}.pt"

    def eval_dir(self, variant: str, rid: str) -> Path:
        return self.eval / variant / rid


DONE = "done.json"


def read_plan(path: Path) -> dict:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"not readable ({type(exc).__name__})", file=path,
                         expected="the plan a reproduce run wrote (or a new --out folder)") from None


def job_names(plan: dict) -> dict[str, list[str]]:
    """The jobs of every stage, in order."""
    split = plan["split"]
    rids = list(plan["recordings"])
    return {
        "import": [f"import-{r}" for r in rids],
        "windows": [f"windows-{r}" for r in split["train"] + split["val"]],
        "train": [f"train-{v}" for v in plan["options"]["models"]],
        "evaluate": [f"eval-{v}-{r}" for v in plan["options"]["models"] for r in split["test"]],
        "report": ["report"],
    }


STAGES = ("import", "windows", "train", "evaluate", "report")
STAGE_TITLES = {"import": "import (validate, road frame, labels, SUMO network)",
                "windows": "training windows (samples, features)", "train": "training (5 models)",
                "evaluate": "evaluation (every frame of the test recordings)",
                "report": "scoring, tables, figures, report"}
