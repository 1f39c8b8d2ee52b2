"""Instance sets on disk: four splits generated deterministically from one seed, cached.

Layout under a root folder (one root per problem family and scale)::

    <root>/instances.json                 manifest: seed, sizes, suffix, tag, names
    <root>/labelled/labelled_000<suffix>   ... labelled_{L-1}
    <root>/unlabelled/unlabelled_000<suffix> ... unlabelled_{U-1}
    <root>/validation/val_000<suffix>      ... val_{V-1}
    <root>/test/test_000<suffix>           ... test_{T-1}

Names are ``<prefix>_<index>`` with the index zero-padded to three digits (wider only past
999); the prefixes differ per split, so a name identifies an instance across the whole set
(labels and solutions are keyed by it). Other files (labels, solutions) may live beside the
instances: only files ending in ``<suffix>`` count as instances.

Seeds: instance ``i`` of split ``k`` (labelled 0, unlabelled 1, validation 2, test 3) gets
``SeedSequence(seed, spawn_key=(k, i))`` -- the same stream as
``SeedSequence(seed).spawn(4)[k].spawn(n)[i]`` -- reduced to one 64-bit integer. It depends
on (seed, split, i) only, so growing or shrinking a split never changes its other instances.

This module knows nothing about graphs: the caller passes ``make(rng_seed) -> instance`` and
``write(instance, path)``; the path-planning experiment reuses it with its own pair.
"""

from __future__ import annotations

import json
import os
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

SPLITS = ("labelled", "unlabelled", "validation", "test")
PREFIXES = {"labelled": "labelled", "unlabelled": "unlabelled", "validation": "val", "test": "test"}
MANIFEST = "instances.json"

# The original code (cotrain-withRL.sh) runs 4 co-training rounds; round r brings in the
# unlabelled batch `unlabeled{r}` (15 graphs each for 60 unlabelled graphs).
PAPER_ROUNDS = 4


class InstanceSetMismatch(ValueError):
    """A root folder holds an instance set made with other settings (seed, sizes, suffix, tag)
    or with files that the settings do not produce."""


class DamagedInstance(ValueError):
    """A cached file (the manifest, an instance) that is not what its writer writes: the message
    names the file and the defect; deleting the file makes the cache generate it again."""


@dataclass(frozen=True)
class SplitSizes:
    """How many instances each split holds."""

    labelled: int
    unlabelled: int
    validation: int
    test: int

    def __post_init__(self):
        for split, n in asdict(self).items():
            if isinstance(n, bool) or not isinstance(n, int) or n < 0:
                raise ValueError(f"SplitSizes.{split}={n!r}: must be a non-negative integer")

    def of(self, split: str) -> int:
        return getattr(self, split)


def instance_name(split: str, index: int) -> str:
    """Name (no suffix) of instance `index` of `split`, e.g. ``val_003``."""
    return f"{PREFIXES[split]}_{index:03d}"


def instance_seed(seed: int, split: str, index: int) -> int:
    """The integer seed of instance `index` of `split`: a function of (seed, split, index) only."""
    ss = np.random.SeedSequence(seed, spawn_key=(SPLITS.index(split), index))
    return int(ss.generate_state(1, dtype=np.uint64)[0])


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write `text` to `path` via a temporary file and os.replace, so that a killed process
    leaves either the old file, or none, never half a file."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _expected_manifest(seed: int, sizes: SplitSizes, suffix: str, tag: str) -> dict[str, Any]:
    return {
        "seed": seed,
        "sizes": asdict(sizes),
        "suffix": suffix,
        "tag": tag,
        "names": {s: [instance_name(s, i) for i in range(sizes.of(s))] for s in SPLITS},
    }


def make_instance_set(
    root: str | os.PathLike,
    sizes: SplitSizes,
    make: Callable[[int], Any],
    write: Callable[[Any, Path], None],
    suffix: str,
    seed: int,
    tag: str = "",
) -> dict[str, list[Path]]:
    """Create (or reuse) the instance set under `root`; return {split: [paths in index order]}.

    `make(rng_seed)` builds instance from its integer seed (see `instance_seed`);
    `write(instance, path)` writes it to `path` (called on a temporary path that is then
    renamed, so a file that exists is complete). `suffix` is the instance file ending
    (e.g. ".edgelist"); `tag` describes the generator (e.g. its parameters) and is stored in the
    manifest so that a root made by another generator is not silently reused.

    Cache: the manifest is written first. When it exists it must equal what (seed, sizes,
    suffix, tag) give, otherwise InstanceSetMismatch; existing instance files are never
    rewritten; missing ones (a killed generation, a deleted file) are generated again --
    deterministically, so they equal what they were; an instance file that the settings do
    not name (e.g. left by larger sizes) raises InstanceSetMismatch.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed={seed!r}: must be a non-negative integer")
    if not suffix:
        raise ValueError("suffix must be non-empty (it tells instance files from labels)")
    seed = int(seed)
    root = Path(root)
    expected = _expected_manifest(seed, sizes, suffix, tag)
    manifest_path = root / MANIFEST
    present_of = cached_instances(root, sizes, suffix, seed, tag)
    if not manifest_path.exists():
        root.mkdir(parents=True, exist_ok=True)
        atomic_write_text(manifest_path, json.dumps(expected, indent=1) + "\n")

    out: dict[str, list[Path]] = {}
    for split in SPLITS:
        folder = root / split
        folder.mkdir(exist_ok=True)
        names = expected["names"][split]
        present = {p.name for _, p in present_of[split]}
        paths = []
        for i, name in enumerate(names):
            path = folder / (name + suffix)
            if path.name not in present:
                tmp = folder / f".{name}.tmp{suffix}"
                write(make(instance_seed(seed, split, i)), tmp)
                os.replace(tmp, path)
            paths.append(path)
        out[split] = paths
    return out


def cached_instances(root: str | os.PathLike, sizes: SplitSizes, suffix: str, seed: int,
                     tag: str = "") -> dict[str, list[tuple[int, Path]]]:
    """{split: [(index, path)]} of the instance files already under `root`, reading nothing but
    the manifest and the folder listings (so a run can check its cache before it writes anything).

    Raises DamagedInstance if the manifest is not the JSON object `make_instance_set` writes,
    InstanceSetMismatch if other settings made it or a file is one the settings do not produce.
    """
    root = Path(root)
    expected = _expected_manifest(int(seed), sizes, suffix, tag)
    manifest_path = root / MANIFEST
    if manifest_path.exists():
        try:
            found = json.loads(manifest_path.read_text())
        except (ValueError, UnicodeDecodeError) as exc:  # an atomic write never leaves this: damage
            raise DamagedInstance(f"{manifest_path}: is not JSON ({exc})") from None
        if not isinstance(found, dict):
            raise DamagedInstance(f"{manifest_path}: is not a JSON object (found {type(found).__name__})")
        if found != expected:
            diff = [k for k in expected if found.get(k) != expected[k]] or ["keys"]
            detail = "; ".join(f"{k}: found {found.get(k)!r}, asked {expected.get(k)!r}"
                               for k in diff if k != "names") or "names differ"
            raise InstanceSetMismatch(f"{manifest_path}: made with other settings ({detail}); "
                                      f"use another root folder")
    out: dict[str, list[tuple[int, Path]]] = {}
    for split in SPLITS:
        folder = root / split
        names = expected["names"][split]
        present = ({p.name for p in folder.iterdir() if p.name.endswith(suffix) and not p.name.startswith(".")}
                   if folder.is_dir() else set())
        unexpected = sorted(present - {n + suffix for n in names})
        if unexpected:
            raise InstanceSetMismatch(
                f"{folder}: instance files the settings do not produce: {', '.join(unexpected[:5])}"
                f"{' ...' if len(unexpected) > 5 else ''} (sizes={asdict(sizes)})"
            )
        out[split] = [(i, folder / (n + suffix)) for i, n in enumerate(names) if n + suffix in present]
    return out


@contextmanager
def as_run_errors(data_dir: str):
    """Cache errors as a run reports them (one line each): a cache made with other settings is a
    config error (exit 2), a damaged manifest is damaged state (exit 1)."""
    from copier_run.errors import ConfigError

    try:
        yield
    except InstanceSetMismatch as exc:
        raise ConfigError("env.data_dir", data_dir, str(exc)) from None
    except DamagedInstance as exc:
        raise damaged(exc) from None


def damaged(exc: Exception, then: str = "regenerated"):
    """The DamagedError of a cached file whose reader refused it (the reader's message names the file)."""
    from copier_run.errors import DamagedError

    return DamagedError(f"{exc}; delete it so it is {then}")


def stamp(paths) -> tuple:
    """What changes when any of `paths` is written: (path, size, mtime) of each that exists."""
    out = []
    for p in paths:
        try:
            st = os.stat(p)
        except FileNotFoundError:
            continue
        out.append((str(p), st.st_size, st.st_mtime_ns))
    return tuple(out)


def unlabelled_batches(paths: Sequence[Path], rounds: int = PAPER_ROUNDS) -> list[list[Path]]:
    """Split the unlabelled instances into `rounds` equal consecutive batches (the paper's 60
    unlabelled graphs -> 4 batches of 15); batch r is what co-training round r brings in."""
    if rounds <= 0 or len(paths) % rounds:
        raise ValueError(f"{len(paths)} unlabelled instances do not split into {rounds} equal batches")
    k = len(paths) // rounds
    return [list(paths[r * k:(r + 1) * k]) for r in range(rounds)]


def unlabelled_for_round(paths: Sequence[Path], r: int, rounds: int = PAPER_ROUNDS,
                         cumulative: bool = False) -> list[Path]:
    """The unlabelled instances of co-training round `r` (0-based): batch r alone, or with
    `cumulative` batches 0..r (the original code also re-runs the new policies on the
    batches of earlier rounds)."""
    batches = unlabelled_batches(paths, rounds)
    if not 0 <= r < rounds:
        raise ValueError(f"round {r} out of range 0..{rounds - 1}")
    return [p for b in batches[: r + 1] for p in b] if cumulative else batches[r]
