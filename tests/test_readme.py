"""README.md and docs/*.md run as written: their Python snippets and shell lines, top to bottom, with tiny budgets.

Every fenced ``python`` and ``bash`` block of a page is run in order in one temporary folder, the
Python ones in one namespace (a later block may use what an earlier one made, as a reader's session
would). Only the budgets shrink: :data:`PYTHON_BUDGETS` and :func:`shell_command` list every
substitution. The installation steps (``pip install``) and the test command itself are skipped.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import matplotlib
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
README = REPO_ROOT / "README.md"

#: (pattern, replacement) applied to each Python snippet: training steps, episodes and evaluation frequency.
PYTHON_BUDGETS = [
    (r"\.learn\(\s*[\d_]+", ".learn(64"),
    (r"\bn_eval_episodes=[\d_]+", "n_eval_episodes=2"),
    (r"\bn_episodes=[\d_]+", "n_episodes=2"),
    (r"\beval_freq=[\d_]+", "eval_freq=32"),
]
#: Off-policy algorithms start learning after 16 steps, LCPO/CPO iterate over 64 (in RL Zoo runs).
ZOO_TINY_PARAMS = {"lcpo": "n_steps:64 batch_size:64", "cpo": "n_steps:64 batch_size:64"}


def readme_blocks(path: Path = README) -> list[tuple[str, str]]:
    """The fenced code blocks of a markdown file, as ``(language, code)`` in order."""
    return re.findall(r"^```(\w+)\n(.*?)^```", path.read_text(encoding="utf-8"), flags=re.MULTILINE | re.DOTALL)


def python_snippet(code: str) -> str:
    """A README Python snippet with :data:`PYTHON_BUDGETS` applied."""
    for pattern, replacement in PYTHON_BUDGETS:
        code = re.sub(pattern, replacement, code)
    return code


def shell_command(line: str) -> str | None:
    """
    A README shell line with tiny budgets, or None when it is not run here.

    ``pip install`` steps and the test command are dropped; the example scripts get ``--steps 300``;
    RL Zoo commands get ``-n 64``, evaluations every 32 steps, 2 trials, and tiny algorithm settings;
    a cost limit of the tuning example becomes 1e9 (a 64-step trial's cost is a matter of chance).
    """
    parts = [part.strip() for part in line.split("&&")]
    parts = [
        part for part in parts if not re.match(r"python3? -m (pip|pytest)\b", part) and not part.startswith("tensorboard")
    ]
    if not parts:
        return None
    command = " && ".join(parts)
    command = re.sub(r"(?<![\w/])examples/", f"{REPO_ROOT}/examples/", command)
    if "train_lsac_cartpole.py" in command:
        command += " --steps 300 --eval-episodes 1 --no-progress"
    if "train_evaluate_certify.py" in command:
        command += " --steps 300 --episodes 2"
    if re.search(r"-m (rl_zoo3|sb3_lyapunov)\.train\b", command):
        # A shell loop over algorithms (``for algo in lcpo cpo; do ... --algo $algo ...; done``) takes the settings of
        # its first algorithm, and the extra arguments go before its ``; done``.
        loop = command.endswith("; done")
        body = command.removesuffix("; done") if loop else command
        algo = re.search(r"--algo (\$?\w+)", body).group(1)  # type: ignore[union-attr]
        if algo.startswith("$"):
            algo = re.search(r"for \w+ in (\w+)", body).group(1)  # type: ignore[union-attr]
        body = re.sub(r"(^|\s)-n \d+", r"\1-n 64", body)
        body = re.sub(r"--eval-freq \d+", "--eval-freq 32", body)
        body = re.sub(r"--n-trials \d+", "--n-trials 2", body)
        body = re.sub(r"optimize_cost_limit:\S+", "optimize_cost_limit:1e9", body)
        if " -n " not in body:
            body += " -n 64"
        body += " --n-eval-envs 1 --eval-episodes 2 --num-threads 1 --seed 0"
        if "-optimize" in body:
            body += " --n-evaluations 1 --sampler random --pruner none --no-optim-plots"
        tiny = ZOO_TINY_PARAMS.get(algo, "learning_starts:16")
        body = body.replace("-params", f"-params {tiny}") if "-params" in body else f"{body} -params {tiny}"
        command = f"{body}; done" if loop else body
    if re.search(r"-m (rl_zoo3|sb3_lyapunov)\.enjoy\b", command):
        command = re.sub(r"(^|\s)-n \d+", r"\1-n 100", command)
    return command


def shell_lines(code: str) -> list[str]:
    """The commands of a shell block: continuation lines joined, comments dropped."""
    joined = code.replace("\\\n", " ")
    lines = [re.sub(r"\s+#.*$", "", line).strip() for line in joined.splitlines()]
    return [line for line in lines if line and not line.startswith("#")]


def test_readme_blocks_are_found_and_every_one_is_handled():
    blocks = readme_blocks()
    languages = {language for language, _ in blocks}
    assert languages <= {"python", "bash"}, languages
    assert sum(language == "python" for language, _ in blocks) >= 4
    assert any("rl_zoo3.train" in code for language, code in blocks if language == "bash")
    assert shell_command('python3 -m pip install torch==2.13.0 && python3 -m pip install -e ".[tests]"') is None
    assert shell_command("python3 -m pip install x && python3 -m pytest -q tests") is None
    zoo = shell_command("python -m rl_zoo3.train --algo lcpo --env CartPoleSafe-v0 -n 20000 --eval-freq 5000")
    assert zoo is not None and "-n 64 " in zoo and "--eval-freq 32" in zoo and "-params n_steps:64" in zoo


#: Each page and what it leaves in the folder where it ran.
PAGES = {
    "README.md": (
        "tb",
        "rec/lsac/seed0.csv",
        "rec/sac/seed0.csv",
        "recovery.pdf",
        "curves.png",
        "study.db",
        "run/evaluations.npz",
    ),
    "docs/evaluation.md": ("logs/sac/CartPoleSafe-v0_1/evaluations.npz", "curves.png", "curves.pdf", "recovery.png"),
    "docs/lsac.md": (),
    "docs/lcpo.md": (),
    "docs/environments.md": (),
    "docs/rl_zoo.md": ("logs/lsac/CartPoleSafe-v0_1", "halfcheetah.png", "study.db"),
}


@pytest.mark.parametrize("page", list(PAGES))
def test_page_runs_as_written_with_tiny_budgets(page, tmp_path):
    matplotlib.use("Agg")
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", MPLBACKEND="Agg")
    env["PATH"] = os.pathsep.join([os.path.dirname(sys.executable), env.get("PATH", "")])
    namespace: dict[str, object] = {"__name__": "__readme__"}
    for language, code in readme_blocks(REPO_ROOT / page):
        if language == "python":
            snippet = python_snippet(code)
            try:
                exec(compile(snippet, f"{page} snippet", "exec"), namespace)
            except Exception as exc:  # pragma: no cover - the message is the point
                pytest.fail(f"{page} snippet failed: {type(exc).__name__}: {exc}\n{snippet}")
            continue
        if language not in ("bash", "sh", "shell"):
            continue  # configuration excerpts (yaml) and examples marked as not runnable here (text)
        for line in shell_lines(code):
            command = shell_command(line)
            if command is None:
                continue
            proc = subprocess.run(
                command, shell=True, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900, check=False
            )
            assert proc.returncode == 0, (
                f"{page} line failed: {line}\nran: {command}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
            )
            assert "Traceback" not in proc.stderr, f"{command}\n{proc.stderr[-3000:]}"
    for written in PAGES[page]:
        assert (tmp_path / written).exists(), written
