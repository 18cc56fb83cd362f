"""The batch spec (TOML, read with :mod:`tomllib`) and the jobs it expands to.

Every key is checked: an unknown section or key, a wrong type, a missing recording,
network or model file stops the batch before anything runs (model files validated as ``cosim`` would: keys, shapes,
finiteness, a DNC-IMM and not the direct classifier), with an
:class:`~sumo_dncimm.common.errors.InputError` naming the file, the key and what was expected.
Relative paths are relative to the spec file. See :mod:`sumo_dncimm.commands.batch` for the format.
"""
from __future__ import annotations

import hashlib
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from ...common.errors import InputError
from ...common.selection import parse_selection
from ...cosim.free import resolve_network
from ...model.modelfile import read_payload
from ...pretrained import pretrained_path
from ...sources.recording import available

SECTIONS = {"batch", "models", "replay", "free"}
BATCH_KEYS = {"name", "out", "retries", "timeout_minutes", "threads_per_run"}
REPLAY_KEYS = {"data", "recordings", "compare_offline", "neighbours", "models"}
FREE_KEYS = {"network", "networks", "demand", "demands", "minutes", "seed", "seeds", "sublane", "models"}
SHIPPED = "shipped"  # the model name / value that means the packaged model
DEFAULT_RETRIES = 1
DEFAULT_TIMEOUT_MIN = 120.0
DEFAULT_FREE_MINUTES = 5.0


@dataclass
class Job:
    """One co-simulation run: ``sumo-dncimm ARGV`` writing into ``out``."""

    name: str
    kind: str  # "replay" | "free"
    argv: list[str]
    out: str
    params: dict
    timeout_s: float
    env: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"name": self.name, "kind": self.kind, "argv": list(self.argv), "out": self.out,
                "params": dict(self.params), "timeout_s": self.timeout_s, "env": dict(self.env)}


@dataclass
class BatchSpec:
    path: Path
    name: str
    out: Path
    retries: int
    timeout_s: float
    threads_per_run: int
    models: dict[str, Path]
    jobs: list[Job]
    text: str
    sha256: str


class _Checker:
    """Typed look-ups in one table of the spec, with errors that say where."""

    def __init__(self, path: Path, where: str, table, allowed: set[str]):
        self.path, self.where = path, where
        if not isinstance(table, dict):
            self.fail(where, "is not a table", "a [section] or [[section]] of key = value lines")
        unknown = sorted(set(table) - allowed)
        if unknown:
            self.fail(f"{where} {unknown[0]}", f"unknown key '{unknown[0]}'", "one of " + ", ".join(sorted(allowed)))
        self.table = table

    def fail(self, column: str, message: str, expected: str):
        raise InputError(message, file=self.path, column=column, expected=expected)

    def get(self, key, kinds, default=None, required=False, expected=""):
        if key not in self.table:
            if required:
                self.fail(f"{self.where} {key}", f"missing key '{key}'", expected)
            return default
        value = self.table[key]
        if isinstance(value, bool) and bool not in kinds:  # TOML true is not the number 1
            self.fail(f"{self.where} {key}", f"{key} = {value!r}", expected)
        if not isinstance(value, kinds):
            self.fail(f"{self.where} {key}", f"{key} = {value!r}", expected)
        return value

    def number_list(self, single: str, plural: str, default, positive=True, integer=False) -> list:
        if single in self.table and plural in self.table:
            self.fail(f"{self.where} {plural}", f"both '{single}' and '{plural}'", "one of them")
        kinds = (int,) if integer else (int, float)
        what = "whole number" if integer else "number"
        if plural in self.table:
            values = self.get(plural, (list,), expected=f"a list of {what}s, e.g. [1, 2]")
        elif single in self.table:
            values = [self.get(single, kinds, expected=f"a {what}")]
        else:
            values = list(default)
        if not values:
            self.fail(f"{self.where} {plural}", "empty list", f"at least one {what}")
        for v in values:
            if isinstance(v, bool) or not isinstance(v, kinds) or (positive and not v > 0):
                self.fail(f"{self.where} {plural}", f"{v!r} in {plural}",
                          f"{'positive ' if positive else ''}{what}s")
        return values


def _resolve(base: Path, text: str) -> Path:
    p = Path(text).expanduser()
    return (p if p.is_absolute() else base / p).resolve()


def _models(path: Path, table) -> dict[str, Path]:
    if table is None:
        return {SHIPPED: pretrained_path().resolve()}
    if not isinstance(table, dict) or not table:
        raise InputError("no models in [models]", file=path, column="[models]",
                         expected='name = "model.pt" lines (or shipped = "shipped")')
    models = {}
    for name, value in table.items():
        if not isinstance(value, str):
            raise InputError(f"{name} = {value!r}", file=path, column=f"[models] {name}",
                             expected='a model file path (string) or "shipped"')
        if not name.replace("-", "").replace("_", "").isalnum():
            raise InputError(f"model name '{name}'", file=path, column=f"[models] {name}",
                             expected="letters, digits, - and _ (it names run folders)")
        p = pretrained_path().resolve() if value == SHIPPED else _resolve(path.parent, value)
        if not p.is_file():
            raise InputError("model file not found", file=p, column=f"[models] {name}",
                             expected="a file written by 'sumo-dncimm train'")
        read_payload(p, "dncimm")  # a broken or wrong model stops the batch before any run starts
        models[name] = p
    return models


def _chosen_models(c: _Checker, models: dict[str, Path]) -> list[str]:
    names = c.get("models", (list,), default=list(models), expected="a list of names from [models]")
    for n in names:
        if n not in models:
            c.fail(f"{c.where} models", f"unknown model '{n}'", "one of " + ", ".join(models))
    return names


def _replay_jobs(path: Path, k: int, table, models, runs: Path, timeout_s: float) -> list[Job]:
    c = _Checker(path, f"[[replay]] #{k}", table, REPLAY_KEYS)
    data = _resolve(path.parent, c.get("data", (str,), required=True,
                                       expected="a folder written by 'sumo-dncimm import'"))
    if not data.exists():
        raise InputError("not found", file=data, column=f"{c.where} data",
                         expected="a folder written by 'sumo-dncimm import'")
    kind, ids = available(data)
    if kind == "raw":
        raise InputError("replays need imported recordings", file=data, column=f"{c.where} data",
                         expected="the output of 'sumo-dncimm import' (not raw highD CSVs)")
    selection = c.get("recordings", (str, list), expected='a selection such as "01-03,07" or a list of ids')
    if isinstance(selection, list):
        if not all(isinstance(s, (str, int)) and not isinstance(s, bool) for s in selection):
            c.fail(f"{c.where} recordings", f"recordings = {selection!r}", "a list of recording ids")
        selection = ",".join(f"{s:02d}" if isinstance(s, int) else s for s in selection)
    if kind == "single":
        folders = [data]
    else:
        chosen = parse_selection(selection, ids, f"{c.where} recordings") if selection else ids
        folders = [data / rid for rid in chosen]
    compare = c.get("compare_offline", (bool,), default=False, expected="true or false")
    neighbours = c.get("neighbours", (str,), default="geometry", expected='"geometry" or "sumo"')
    if neighbours not in ("geometry", "sumo"):
        c.fail(f"{c.where} neighbours", f"neighbours = {neighbours!r}", '"geometry" or "sumo"')
    jobs = []
    for folder in folders:
        for m in _chosen_models(c, models):
            name = f"replay-{folder.name}-{m}"
            argv = ["cosim", str(folder), "--model", str(models[m]), "--out", str(runs / name),
                    "--neighbours", neighbours] + (["--compare-offline"] if compare else [])
            jobs.append(Job(name, "replay", argv, str(runs / name),
                            {"model": m, "recording": folder.name, "source": str(folder)}, timeout_s))
    return jobs


def _free_jobs(path: Path, k: int, table, models, runs: Path, timeout_s: float) -> list[Job]:
    c = _Checker(path, f"[[free]] #{k}", table, FREE_KEYS)
    if "network" in c.table and "networks" in c.table:
        c.fail(f"{c.where} networks", "both 'network' and 'networks'", "one of them")
    if "networks" in c.table:
        networks = c.get("networks", (list,), expected="a list of network names")
    else:
        networks = [c.get("network", (str,), default="highway3x3", expected="a network name, e.g. highway3x3")]
    if not networks or not all(isinstance(n, str) for n in networks):
        c.fail(f"{c.where} networks", f"networks = {networks!r}", "a non-empty list of network names")
    # a name is a shipped network; a path (with a slash) is relative to the spec, as other paths
    networks = [str(_resolve(path.parent, n)) if "/" in n else n for n in networks]
    for n in networks:
        try:
            resolve_network(n)
        except InputError as exc:
            c.fail(f"{c.where} network", exc.detail, exc.expected or "a shipped network")
    demands = c.number_list("demand", "demands", [], positive=True)
    minutes = c.get("minutes", (int, float), default=DEFAULT_FREE_MINUTES, expected="a positive number of minutes")
    if not minutes > 0:
        c.fail(f"{c.where} minutes", f"minutes = {minutes!r}", "a positive number of minutes")
    seeds = c.number_list("seed", "seeds", [0], positive=False, integer=True)
    sublane = c.get("sublane", (bool,), default=True, expected="true or false")
    jobs = []
    for net in networks:
        net_name = Path(net).name
        for d in demands:
            for s in seeds:
                for m in _chosen_models(c, models):
                    name = f"free-{net_name}-{d:g}vph-{minutes:g}min-seed{s}-{m}" + ("" if sublane else "-nosublane")
                    argv = ["cosim", "--free", "--network", net, "--demand", f"{d:g}", "--minutes", f"{minutes:g}",
                            "--seed", str(s), "--model", str(models[m]), "--out", str(runs / name)]
                    if not sublane:
                        argv.append("--no-sublane")
                    jobs.append(Job(name, "free", argv, str(runs / name),
                                    {"model": m, "network": net_name, "demand_veh_per_h": float(d),
                                     "minutes": float(minutes), "seed": int(s), "sublane": sublane}, timeout_s))
    return jobs


def load_spec(path: Path, out: Path | None = None) -> BatchSpec:
    """Read and check a batch spec; expand it to jobs (``out`` overrides [batch] out)."""
    path = Path(path)
    if not path.is_file():
        raise InputError("not found", file=path, expected="a batch spec (TOML), e.g. docs/batch-example.toml")
    raw = path.read_bytes()
    try:
        spec = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise InputError("not UTF-8 text", file=path, expected="a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        line = getattr(exc, "lineno", None)
        raise InputError(f"not valid TOML ({str(exc).split(' (at')[0]})", file=path, row=line,
                         expected="TOML as in docs/batch-example.toml") from None
    unknown = sorted(set(spec) - SECTIONS)
    if unknown:
        raise InputError(f"unknown section '{unknown[0]}'", file=path, column=unknown[0],
                         expected="[batch], [models], [[replay]] and [[free]]")
    path = path.resolve()
    b = _Checker(path, "[batch]", spec.get("batch", {}), BATCH_KEYS)
    name = b.get("name", (str,), default=path.stem, expected="a name (string)")
    out_text = b.get("out", (str,), default=f"{path.stem}-out", expected="an output folder (string)")
    out = Path(out).resolve() if out else _resolve(path.parent, out_text)
    retries = b.get("retries", (int,), default=DEFAULT_RETRIES, expected="0 or more extra attempts")
    if retries < 0:
        b.fail("[batch] retries", f"retries = {retries}", "0 or more extra attempts")
    timeout_min = b.get("timeout_minutes", (int, float), default=DEFAULT_TIMEOUT_MIN, expected="positive minutes")
    if not timeout_min > 0:
        b.fail("[batch] timeout_minutes", f"timeout_minutes = {timeout_min}", "positive minutes")
    threads = b.get("threads_per_run", (int,), default=1, expected="a whole number >= 1")
    if threads < 1:
        b.fail("[batch] threads_per_run", f"threads_per_run = {threads}", "a whole number >= 1")
    models = _models(path, spec.get("models"))
    runs = out / "runs"
    jobs: list[Job] = []
    for key, make in (("replay", _replay_jobs), ("free", _free_jobs)):
        tables = spec.get(key, [])
        if not isinstance(tables, list):
            raise InputError(f"[{key}] is a single table", file=path, column=key,
                             expected=f"[[{key}]] (double brackets: one or more run groups)")
        for k, table in enumerate(tables, 1):
            jobs += make(path, k, table, models, runs, timeout_min * 60.0)
    if not jobs:
        raise InputError("no runs", file=path, column="[[replay]] / [[free]]",
                         expected="at least one [[replay]] or [[free]] group")
    seen = {}
    for j in jobs:
        if j.name in seen:
            raise InputError(f"run '{j.name}' appears twice", file=path, column=j.name,
                             expected="each (recording or network, demand, seed, model) once")
        seen[j.name] = j
    env = {k: str(threads) for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    for j in jobs:
        j.env.update(env)
    return BatchSpec(path, name, out, retries, timeout_min * 60.0, threads, models, jobs,
                     raw.decode("utf-8"), hashlib.sha256(raw).hexdigest())
