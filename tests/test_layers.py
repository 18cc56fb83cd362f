"""The house as the architecture says: every module imports only from its own layer or
below, there is no import circle, and imports hide inside functions only where the
command line keeps ``--help`` fast (or for the few heavy or optional packages named here).

The imports are read from the source with :mod:`ast` (nothing is imported), including
those inside functions, so a circle dodged by a late import is still a circle.
"""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("highd_import", "sumo_dncimm")

# Lowest first; a module belongs to the first layer with a prefix that matches it.
LAYERS = [
    ("common", ["sumo_dncimm.common", "sumo_dncimm.settings"]),
    ("data makers", ["highd_import", "sumo_dncimm.generator", "sumo_dncimm.sensor", "sumo_dncimm.progress",
                     "sumo_dncimm.torch_threads", "sumo_dncimm.pretrained"]),
    ("sources", ["sumo_dncimm.snapshot", "sumo_dncimm.sources"]),
    ("features, imm", ["sumo_dncimm.features", "sumo_dncimm.imm"]),
    ("model", ["sumo_dncimm.model"]),
    ("predictor", ["sumo_dncimm.predictor"]),
    ("training, evaluation, cosim", ["sumo_dncimm.training", "sumo_dncimm.evaluation", "sumo_dncimm.cosim"]),
    ("reports, plots", ["sumo_dncimm.reports", "sumo_dncimm.plots"]),
    ("commands", ["sumo_dncimm.commands"]),
    ("cli", ["sumo_dncimm.cli", "sumo_dncimm"]),
]
# Figures receive posteriors: what loads a model or runs the bank is not for plots/.
PLOTS_MAY_NOT = ("sumo_dncimm.model.modelfile", "sumo_dncimm.model.bank", "sumo_dncimm.predictor",
                 "sumo_dncimm.evaluation.offline", "sumo_dncimm.cosim", "sumo_dncimm.reports")
NEVER_IMPORT_REPORTS = ("sumo_dncimm.evaluation", "sumo_dncimm.cosim", "sumo_dncimm.plots")
# Imports inside a function: the command line's (so that --help needs no torch or SUMO),
# the package's lazy DNCIMMListener, reproduce's jobs (each process imports only what its
# job uses: no torch in the import and windows jobs) and its package's lazy runner, and
# third-party packages that are heavy or optional.
LAZY_MODULES = ("sumo_dncimm.cli", "sumo_dncimm", "sumo_dncimm.commands.reproduce.jobs",
                "sumo_dncimm.commands.reproduce")
# Circles known and left to their owners, with the late import that hides each: none
# (the last, generator.networks <-> generator.locations, was cut by generator/shipped.py).
KNOWN_CIRCLES: list[set[str]] = []
KNOWN_LATE: set[tuple[str, str]] = set()
LAZY_PACKAGES = {"libsumo": "loads SUMO; one simulation per process, imported when a run asks for it",
                 "distributed": "heavy; only for batch runs on a Dask cluster",
                 "filterpy": "a test extra, only for the bench's FilterPy comparison"}


def _modules() -> dict[str, tuple[Path, bool]]:
    mods = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            is_pkg = parts[-1] == "__init__"
            mods[".".join(parts[:-1] if is_pkg else parts)] = (path, is_pkg)
    return mods


MODULES = _modules()


def _targets(mod: str, is_pkg: bool, node) -> list[str]:
    """The modules an import statement names (``from a import b`` is a.b when that is a module)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if node.level:
        base = mod.split(".")[:len(mod.split(".")) - node.level + (1 if is_pkg else 0)]
        prefix = ".".join(base + ([node.module] if node.module else []))
    else:
        prefix = node.module
    return [f"{prefix}.{a.name}" if f"{prefix}.{a.name}" in MODULES else prefix for a in node.names]


def _imports() -> list[tuple[str, str, int, bool]]:
    """(module, imported name, line, inside a function) of every import statement."""
    out = []
    for mod, (path, is_pkg) in MODULES.items():
        tree = ast.parse(path.read_text())
        top = {id(n) for n in tree.body}
        top |= {id(n) for t in tree.body if isinstance(t, (ast.If, ast.Try)) for n in ast.walk(t)}
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                for target in _targets(mod, is_pkg, node):
                    out.append((mod, target, node.lineno, id(node) not in top))
    return out


IMPORTS = _imports()


def _internal(name: str) -> str | None:
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def layer_of(mod: str) -> int:
    for k, (_, prefixes) in enumerate(LAYERS):
        if any(mod == p or mod.startswith(p + ".") for p in prefixes):
            return k
    raise AssertionError(f"{mod} belongs to no layer: add it to LAYERS")


def _edges() -> dict[str, set[str]]:
    edges: dict[str, set[str]] = {m: set() for m in MODULES}
    for mod, target, _, _ in IMPORTS:
        t = _internal(target)
        if t and t != mod and not (mod in LAZY_MODULES and mod == "sumo_dncimm"):
            edges[mod].add(t)
    return edges


def test_every_module_has_a_layer():
    for mod in MODULES:
        layer_of(mod)


def test_nothing_imports_from_a_layer_above():
    upward = [f"{mod} (layer '{LAYERS[layer_of(mod)][0]}', line {line}) imports {t} (layer '{LAYERS[layer_of(t)][0]}')"
              for mod, target, line, _ in IMPORTS if (t := _internal(target)) and layer_of(t) > layer_of(mod)]
    assert not upward, "\n".join(upward)


def test_there_is_no_import_circle():
    edges = _edges()
    index, low, stack, on, cycles, counter = {}, {}, [], set(), [], [0]

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in edges:
        if v not in index:
            visit(v)
    assert not [c for c in cycles if set(c) not in KNOWN_CIRCLES], cycles


def test_figures_and_the_library_do_not_reach_into_commands_reports_or_models():
    bad = []
    for mod, target, line, _ in IMPORTS:
        t = _internal(target) or ""
        if mod.startswith("sumo_dncimm.plots") and t.startswith(PLOTS_MAY_NOT):
            bad.append(f"{mod}:{line} imports {t}")
        if mod.startswith(NEVER_IMPORT_REPORTS) and t.startswith("sumo_dncimm.reports"):
            bad.append(f"{mod}:{line} imports {t}")
        if mod.startswith("highd_import") and t.startswith("sumo_dncimm") and not t.startswith("sumo_dncimm.common"):
            bad.append(f"{mod}:{line} imports {t} (the importer knows nothing of the plugin)")
        if mod.startswith("sumo_dncimm.generator") and t.startswith("highd_import") and t != "highd_import.columns":
            bad.append(f"{mod}:{line} imports {t} (the generator shares only column names with the importer)")
    assert not bad, "\n".join(bad)


def test_imports_inside_functions_only_where_documented():
    hidden = []
    for mod, target, line, inner in IMPORTS:
        if not inner or mod in LAZY_MODULES or (mod, _internal(target)) in KNOWN_LATE:
            continue
        if _internal(target) or target.split(".")[0] not in LAZY_PACKAGES:
            hidden.append(f"{mod}:{line} imports {target} inside a function")
    assert not hidden, "\n".join(hidden)


def test_the_checks_find_what_they_look_for():
    """The parser sees late and relative imports: a module that imported a higher layer
    inside a function would be caught (the rules could not pass by seeing nothing)."""
    assert ("sumo_dncimm.cli", "sumo_dncimm.commands.evaluate") in {(m, _internal(t)) for m, t, _, inner in IMPORTS
                                                                     if inner}
    assert ("sumo_dncimm.commands.figures", "sumo_dncimm.plots.modes") in {(m, _internal(t)) for m, t, _, _ in IMPORTS}
    assert layer_of("sumo_dncimm.features.instant") < layer_of("sumo_dncimm.model.bank") < \
        layer_of("sumo_dncimm.commands.plot")
    assert len(MODULES) > 80 and len(IMPORTS) > 400
