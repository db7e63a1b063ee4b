"""
Throughput of two versions of the package, interleaved: is a change slower than the code before it?

Usage (from a temporary directory; each tree is a checkout of the repository, e.g. ``git worktree add``)::

    python <repository>/benchmarks/versions.py --before <tree before> --after <tree after> --pairs 6 \\
        -- --env-ids HalfCheetahSafe-v0 --algos sac ssac --steps 300 --rounds 3

Each pair runs ``benchmarks/throughput.py`` of the ``--before`` tree, then that of the ``--after`` tree (the order
alternates from pair to pair), each in its own process with its tree first on ``PYTHONPATH`` and the arguments after
``--``. Every run times its algorithms against SB3's SAC in the same rounds (``throughput.py``), so the figure of a
pair is ``(algo/sac after) / (algo/sac before)``, two ratios measured a minute apart: a slow spell of a shared CPU
that spans both runs of a pair cancels out, and the median over the pairs is printed with its range.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys

#: A ratio line of ``throughput.py``: ``    ssac/sac = 0.812 [0.790, 0.830]  (ratio of medians 0.815)``.
RATIO = re.compile(r"^\s+(\S+)/sac = ([0-9.]+) \[")
#: An environment's heading line of ``throughput.py``.
HEADING = re.compile(r"^(\S+): \d+ rounds x")


def ratios(tree: str, arguments: list[str]) -> dict[tuple[str, str], float]:
    """
    :param tree: A checkout of the repository (its ``benchmarks/throughput.py`` and package are used).
    :param arguments: ``throughput.py``'s arguments.
    :return: ``(env_id, algo)`` -> the run's median in-round ratio to SAC.
    """
    script = os.path.join(tree, "benchmarks", "throughput.py")
    if not os.path.exists(script):
        raise FileNotFoundError(f"{tree!r} has no benchmarks/throughput.py: not a checkout of this repository")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([tree, os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)}
    output = subprocess.run([sys.executable, script, *arguments], env=env, capture_output=True, text=True, check=True).stdout
    found: dict[tuple[str, str], float] = {}
    env_id = ""
    for line in output.splitlines():
        if heading := HEADING.match(line):
            env_id = heading.group(1)
        elif ratio := RATIO.match(line):
            found[(env_id, ratio.group(1))] = float(ratio.group(2))
    if not found:
        raise RuntimeError(f"no ratio to sac in the output of {script} (include sac in --algos):\n{output}")
    return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--before", required=True, help="checkout of the code before the change")
    parser.add_argument("--after", required=True, help="checkout of the code after the change")
    parser.add_argument("--pairs", type=int, default=6, help="before/after pairs of runs")
    parser.add_argument("throughput_args", nargs=argparse.REMAINDER, help="-- then throughput.py's arguments")
    args = parser.parse_args()
    if args.pairs < 1:
        parser.error(f"--pairs must be >= 1, got {args.pairs}")
    arguments = args.throughput_args[1:] if args.throughput_args[:1] == ["--"] else args.throughput_args
    per_pair: dict[tuple[str, str], list[float]] = {}
    for pair in range(args.pairs):
        order = ("before", "after") if pair % 2 == 0 else ("after", "before")
        run = {which: ratios(getattr(args, which), arguments) for which in order}
        for key in run["after"].keys() & run["before"].keys():
            per_pair.setdefault(key, []).append(run["after"][key] / run["before"][key])
        figures = ", ".join(
            f"{env}/{algo} {run['before'][(env, algo)]:.3f} -> {run['after'][(env, algo)]:.3f}"
            for env, algo in sorted(run["after"].keys() & run["before"].keys())
        )
        print(f"pair {pair + 1} ({order[0]} first): ratio to sac {figures}", flush=True)
    print(f"after / before, median [min, max] over {args.pairs} pairs:")
    for (env_id, algo), values in sorted(per_pair.items()):
        print(f"  {env_id} {algo}: {statistics.median(values):.3f} [{min(values):.3f}, {max(values):.3f}]")


if __name__ == "__main__":
    main()
