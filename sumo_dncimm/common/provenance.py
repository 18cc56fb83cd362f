"""What made a file: content hashes, the digest of the code that wrote it, the git commit.

A table in the README is only reproducible if one can tell whether one's own copy of the
data is the copy that was scored. Generated recordings depend on the generator's code
(a change of a driver model changes every file), so ``generate`` writes beside each
recording the digest of that code and the hash of each file it wrote
(:func:`generated_record`), and ``evaluate`` records a digest of the data it scored
(:func:`data_digest` over the sha256 of the recordings' tracks files).
"""
from __future__ import annotations

import hashlib
import subprocess
from functools import lru_cache
from importlib import metadata
from pathlib import Path

from .version import __version__

PACKAGE_ROOT = Path(__file__).resolve().parents[1]  # sumo_dncimm/
REPO_ROOT = PACKAGE_ROOT.parent
# The code that decides a generated recording's bytes: the generator, the sensor model and
# the highD column definitions the writer follows.
GENERATOR_SOURCES = (PACKAGE_ROOT / "generator", PACKAGE_ROOT / "sensor.py",
                     REPO_ROOT / "highd_import" / "columns.py")
DIGEST_CHARS = 16  # [hex digits] of the short digests (64 bits: no accidental collision)
GIT_TIMEOUT = 5.0  # [s] a git that hangs must not stall a generator worker


def file_sha256(path: str | Path) -> str:
    """sha256 of a file's bytes (hex), read in blocks of 1 MiB."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def source_digest(paths=GENERATOR_SOURCES) -> str:
    """Short sha256 over the ``.py`` files under ``paths`` (name relative to the repository
    and bytes of each, in sorted order): the same digest means the same code."""
    files = []
    for p in map(Path, paths):
        files.extend(sorted(p.rglob("*.py")) if p.is_dir() else [p] if p.exists() else [])
    h = hashlib.sha256()
    for f in sorted(set(files)):
        rel = f.relative_to(REPO_ROOT) if f.is_relative_to(REPO_ROOT) else f
        h.update(str(rel).encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()[:DIGEST_CHARS]


@lru_cache(maxsize=1)
def git_state(root: str = str(REPO_ROOT)) -> dict | None:
    """``{"commit": sha, "dirty": bool}`` of the checkout the package runs from, or None
    when it is not a git checkout (an installed wheel) or git is absent."""
    try:
        def git(*args):
            return subprocess.run(["git", "-C", root, *args], capture_output=True, text=True,
                                  timeout=GIT_TIMEOUT, check=True).stdout.strip()
        commit = git("rev-parse", "HEAD")
        dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "dirty": dirty} if commit else None


def installed_version(distribution: str) -> str | None:
    """The installed version of a PyPI distribution (SUMO's output depends on its version)."""
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


FINGERPRINT_KEYS = ("id", "locationId", "month", "weekDay", "startTime", "duration",
                    "numVehicles", "totalDrivenDistance", "totalDrivenTime")


def meta_fingerprint(meta: dict) -> str:
    """A short hash of a recording's meta data (recordingMeta's values, read as
    :func:`highd_import.reader.read_recording_meta` reads them): tells whether two
    recordings of one id are the same (model files record it for their training recordings)."""
    text = "|".join(f"{k}={meta.get(k)}" for k in FINGERPRINT_KEYS)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def data_digest(hashes: dict[str, str]) -> str:
    """Short digest of a data set from one hash per recording ``{rid: hash}`` (``evaluate``:
    the sha256 of each recording's tracks file): equal digests, the same recordings."""
    text = "|".join(f"{rid}={h}" for rid, h in sorted(hashes.items()))
    return hashlib.sha256(text.encode()).hexdigest()[:DIGEST_CHARS]


def generated_record(job: dict, files: dict[str, Path]) -> dict:
    """What ``generate`` writes beside a recording (``sumo_truth/XX_generator.json``): the
    job (seed, index, recipe, lateral model, sensor noise), the package's and SUMO's versions, the digest of
    the generator's code, the git checkout where there is one and the sha256 of each file
    written."""
    return {"job": job, "sumo_dncimm": __version__, "sumo": installed_version("eclipse-sumo"),
            "generator_sha256": source_digest(),
            "git": git_state(),
            "files": {name: file_sha256(p) for name, p in sorted(files.items())}}
