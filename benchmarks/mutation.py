"""Mutation score of spinevtk's packages: how many small code changes the tests notice (issue 29).

mutmut's mutation operators (``mutmut`` 2.x: a number + 1, ``<`` for ``<=``, ``-`` for ``+``,
``None`` for a value, ``and`` for ``or``, a dropped argument, ...) make the mutants; this script
applies each one alone to a copy of the repository and runs only the tests that cover its
package, so a sample finishes in minutes instead of the hours a full ``mutmut run`` takes with
the whole suite. String and f-string mutants (error messages) are left out: most of them are
equivalent for the tests and the rest are checked by the error-message tests already.

Too slow for CI: run it by hand. Each mutant costs one pytest run of its package's tests
(stopped at the first failure), about 5-40 s here.

Examples
--------
Fifteen mutants of every package, the seed the README's table used::

    python benchmarks/mutation.py --sample 15 --seed 29

One package, every mutant of one file, two runs at a time::

    python benchmarks/mutation.py --package io --file spinevtk/io/nifti.py --jobs 2

The list of mutants only (no test run)::

    python benchmarks/mutation.py --package render --list
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

ROOT = Path(__file__).resolve().parents[1]

# package -> (the files mutated, the tests that cover them, pytest's options); the tests are the
# ones that exercise the package directly, fastest first so that a killed mutant stops early. Left
# out for time: test_column.py (80 s; the column variants, also run by test_segment_spine.py),
# test_io_fast.py, and test_batch.py's 200-study and interrupted runs (each mutant of batch.py cost
# up to 5 minutes with them; the other batch tests run the same code paths).
# The DICOMweb client moved from pacs/ to io/ (issue 28); its mutants stay with the PACS tests
DICOMWEB = ["spinevtk/io/dicomweb.py", "spinevtk/io/credentials.py", "spinevtk/io/dicomweb_tables.py"]
PACKAGES = {
    "io": (
        ["spinevtk/io"],
        [
            "tests/test_io_geometry_independent.py",
            "tests/test_io_edges.py",
            "tests/test_io_formats.py",
            "tests/test_io_seg.py",
            "tests/test_io_files.py",
            "tests/test_io_hard_cases.py",
            "tests/test_io_reader.py",
        ],
        [],
    ),
    "segment": (
        ["spinevtk/segment"],
        [
            "tests/test_segment_edges.py",
            "tests/test_segment.py",
            "tests/test_segment_spine.py",
            "tests/test_levels.py",
        ],
        [],
    ),
    "render": (
        ["spinevtk/render"],
        [
            "tests/test_render_invariants.py",
            "tests/test_brick_leaping.py",
            "tests/test_skipping.py",
            "tests/test_preintegration.py",
            "tests/test_render.py",
        ],
        [],
    ),
    "pacs": (
        ["spinevtk/pacs", *DICOMWEB],
        [
            "tests/test_pacs_errors.py",
            "tests/test_dicomweb_auth.py",
            "tests/test_dicomweb_faults.py",
            "tests/test_pacs.py",
        ],
        [],
    ),
    "batch": (
        ["spinevtk/batch.py"],
        ["tests/test_batch_errors.py", "tests/test_batch.py"],
        ["-k", "not test_200_studies and not test_an_interrupted_batch"],
    ),
}
# the types of parso node whose mutants are made; "string" and "fstring" are left out (see above)
MUTATION_TYPES = {
    "operator",
    "keyword",
    "number",
    "name",
    "argument",
    "or_test",
    "and_test",
    "lambdef",
    "expr_stmt",
    "decorator",
    "annassign",
}
COPIED = ["spinevtk", "tests", "plugins", "pyproject.toml", "benchmarks"]


@dataclass(frozen=True)
class Mutant:
    """One mutant: a file, the line (0-based) and mutmut's index of the change on that line."""

    package: str
    path: str
    line_number: int
    index: int
    line: str

    @property
    def key(self) -> str:
        return f"{self.path}:{self.line_number + 1}#{self.index}"


def _mutmut():
    try:
        import mutmut
    except ImportError:
        sys.exit(
            "benchmarks/mutation.py needs mutmut 2: pip install 'mutmut>=2.5,<3' (or pip install -e '.[mutation]')"
        )
    return mutmut


def _context(mutmut, path: Path, source: str, mutation_id=None):
    config = SimpleNamespace(mutation_types_to_apply=MUTATION_TYPES, covered_lines_by_filename=None)
    options = {"mutation_id": mutation_id} if mutation_id is not None else {}
    return mutmut.Context(source=source, filename=str(path), config=config, **options)


def list_mutants(package: str, only_file: str | None = None) -> list[Mutant]:
    """Every mutant of a package's files, in file and line order."""
    mutmut = _mutmut()
    roots, _, _ = PACKAGES[package]
    files = []
    for root in roots:
        path = ROOT / root
        files += sorted(path.rglob("*.py")) if path.is_dir() else [path]
    if package == "io":  # the DICOMweb client is mutated with the PACS tests
        files = [f for f in files if str(f.relative_to(ROOT)) not in DICOMWEB]
    mutants = []
    for path in files:
        relative = str(path.relative_to(ROOT))
        if only_file and relative != only_file:
            continue
        source = path.read_text()
        for found in mutmut.list_mutations(_context(mutmut, path, source)):
            mutants.append(Mutant(package, relative, found.line_number, found.index, found.line))
    return mutants


def mutated_source(mutant: Mutant, source: str) -> str:
    mutmut = _mutmut()
    mutation_id = mutmut.RelativeMutationID(
        line=mutant.line, index=mutant.index, line_number=mutant.line_number, filename=mutant.path
    )
    text, count = mutmut.mutate(_context(mutmut, ROOT / mutant.path, source, mutation_id))
    if count != 1:
        raise RuntimeError(f"{mutant.key}: mutmut applied {count} mutations, expected 1")
    return text


def _copy_repository(destination: Path, shared: Path) -> Path:
    """A copy of the repository beside a link to ../shared, so that the data tests run too."""
    repository = destination / "repo"
    repository.mkdir(parents=True)
    for name in COPIED:
        source = ROOT / name
        if source.is_dir():
            shutil.copytree(source, repository / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        elif source.exists():
            shutil.copy2(source, repository / name)
    if shared.exists():
        (destination / "shared").symlink_to(shared)
    return repository


def _run_tests(repository: Path, tests: list[str], options: list[str], timeout: float) -> tuple[str, float]:
    """'killed', 'survived' or 'timeout' (counted as killed, as mutmut does) and the seconds."""
    environment = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")  # a stale .pyc could hide a mutant
    present = [t for t in tests if (repository / t).exists()]
    command = [
        sys.executable,
        "-m",
        "pytest",
        "-x",
        "-q",
        "-p",
        "no:cacheprovider",
        "-o",
        "addopts=",
        *present,
    ]
    start = time.perf_counter()
    try:
        done = subprocess.run(
            command, cwd=repository, env=environment, capture_output=True, timeout=timeout, check=False
        )
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - start
    seconds = time.perf_counter() - start
    if done.returncode == 0:
        return "survived", seconds
    if done.returncode == 5:
        raise RuntimeError(f"no tests collected: {done.stdout.decode()[-2000:]}")
    # 1 failed; 2 interrupted, 3 internal error, 4 usage error: a mutant that breaks the import of
    # the package (conftest imports spinevtk) stops pytest before any test, and is noticed
    return "killed", seconds


def run_package(package, mutants, jobs, timeout_factor, log, shared=ROOT.parent / "shared"):
    """Run the baseline, then every mutant on its own copy of the repository; the results."""
    _, tests, options = PACKAGES[package]
    with tempfile.TemporaryDirectory(prefix=f"spinevtk-mutation-{package}-") as scratch:
        copies = [_copy_repository(Path(scratch) / f"copy{n}", shared) for n in range(jobs)]
        status, baseline = _run_tests(copies[0], tests, options, timeout=3600)
        if status != "survived":
            raise RuntimeError(f"{package}: the tests fail without any mutant; fix them first")
        log(f"{package}: baseline {baseline:.0f} s, {len(mutants)} mutants, tests {' '.join(tests)}")
        timeout = max(60.0, timeout_factor * baseline)

        def one(item):
            number, mutant = item
            repository = copies[number % jobs]
            target = repository / mutant.path
            original = target.read_text()
            try:
                target.write_text(mutated_source(mutant, original))
                status, seconds = _run_tests(repository, tests, options, timeout)
            finally:
                target.write_text(original)
            return mutant, status, seconds

        results = []
        # one mutant per copy at a time: the copies are the workers' own trees
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            for batch_start in range(0, len(mutants), jobs):
                batch = list(enumerate(mutants))[batch_start : batch_start + jobs]
                for mutant, status, seconds in pool.map(one, batch):
                    results.append({"mutant": mutant.key, "line": mutant.line.strip(), "status": status})
                    log(f"  {status:8s} {seconds:5.0f} s  {mutant.key}  {mutant.line.strip()[:90]}")
    return results


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--package", action="append", choices=list(PACKAGES), help="default: every package")
    parser.add_argument("--file", help="only the mutants of this file (a path from the repository root)")
    parser.add_argument("--sample", type=int, help="N mutants per package, drawn with --seed (default: all)")
    parser.add_argument("--seed", type=int, default=29)
    parser.add_argument("--jobs", type=int, default=1, help="pytest runs at a time (each on its own copy)")
    parser.add_argument("--timeout-factor", type=float, default=4.0, help="a mutant's limit, x the baseline")
    parser.add_argument("--list", action="store_true", help="list the chosen mutants and stop")
    parser.add_argument("--json", type=Path, help="write every mutant's result here")
    parser.add_argument("--shared", type=Path, default=ROOT.parent / "shared", help="the shared data folder")
    args = parser.parse_args(argv)

    def log(text):
        print(text, flush=True)

    chosen = {}
    for package in args.package or list(PACKAGES):
        mutants = list_mutants(package, args.file)
        total = len(mutants)
        if args.sample and args.sample < total:
            mutants = sorted(sorted(mutants, key=lambda m: _draw(m, args.seed))[: args.sample], key=_order)
        chosen[package] = (mutants, total)
        if args.list:
            log(f"{package}: {len(mutants)} of {total} mutants")
            for mutant in mutants:
                log(f"  {mutant.key}  {mutant.line.strip()[:100]}")
                log(f"  {' ' * len(mutant.key)}  -> {_mutated_line(mutant).strip()[:100]}")
    if args.list:
        return 0
    summary, everything = [], {}
    for package, (mutants, total) in chosen.items():
        results = run_package(package, mutants, args.jobs, args.timeout_factor, log, args.shared)
        everything[package] = results
        killed = sum(r["status"] in ("killed", "timeout") for r in results)
        summary.append((package, killed, len(results), total))
    log("\npackage   killed / sampled (of all mutants)   score")
    for package, killed, sampled, total in summary:
        log(
            f"{package:9s} {killed:3d} / {sampled:3d} (of {total:5d})              {killed / max(sampled, 1):6.0%}"
        )
    for package, results in everything.items():
        for result in results:
            if result["status"] == "survived":
                log(f"survived  {result['mutant']}  {result['line'][:100]}")
    if args.json:
        args.json.write_text(json.dumps(everything, indent=1))
    return 0


def _mutated_line(mutant: Mutant) -> str:
    """The mutant's line as the mutation leaves it (the first changed line)."""
    before = (ROOT / mutant.path).read_text()
    after = mutated_source(mutant, before)
    changed = [b for a, b in zip(before.splitlines(), after.splitlines()) if a != b]
    return changed[0] if changed else "(a line removed)"


def _draw(mutant: Mutant, seed: int) -> str:
    """A mutant's place in the seeded draw: a hash of what it changes, not of its position in the
    list, so that an edit elsewhere in the package (a fix between two runs) keeps the sample."""
    text = f"{seed}:{mutant.path}:{mutant.line.strip()}:{mutant.index}"
    return hashlib.sha256(text.encode()).hexdigest()


def _order(mutant: Mutant):
    return mutant.path, mutant.line_number, mutant.index


if __name__ == "__main__":
    sys.exit(main())
