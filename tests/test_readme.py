"""README.md and every docs page run as written: their Python snippets and shell lines, top to bottom, with tiny budgets.

Every fenced ``python`` and ``bash`` block of a page (README.md, ``docs/*.md``, ``docs/investigations/*.md``) is run
in order in one temporary folder, the Python ones in one namespace (a later block may use what an earlier one made, as
a reader's session would). Only the budgets shrink: :data:`PYTHON_BUDGETS` and :func:`shell_command` list every
substitution. The installation steps (``pip install``) and the test command itself are skipped, and
``python -m experiments.run`` only prints its jobs (``--dry-run``). A block that is not meant to run says so by its
fence language (:data:`NOT_RUN_LANGUAGES`: ``console``/``text`` for output or commands that need other machines,
``yaml`` excerpts, MyST directives such as ``{toctree}``); a fence without a language is an error.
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
CI_SCRIPT = REPO_ROOT / ".ci" / "run"

#: Fence languages that are run: Python snippets and shell lines.
RUN_LANGUAGES = {"python", "bash", "sh", "shell"}
#: Fence languages that are shown, not run. MyST directives (``{toctree}``, ``{eval-rst}``, ...) are not run either.
NOT_RUN_LANGUAGES = {"console", "text", "yaml", "ini", "toml", "json", "bibtex"}

#: (pattern, replacement) applied to each Python snippet: training steps, episodes and evaluation frequency.
PYTHON_BUDGETS = [
    (r"\.learn\(\s*[\d_]+", ".learn(64"),
    (r"\bn_eval_episodes=[\d_]+", "n_eval_episodes=2"),
    (r"\bn_episodes=[\d_]+", "n_episodes=2"),
    (r"\beval_freq=[\d_]+", "eval_freq=32"),
]
#: Off-policy algorithms start learning after 16 steps, LCPO/CPO iterate over 64 (in RL Zoo runs).
ZOO_TINY_PARAMS = {"lcpo": "n_steps:64 batch_size:64", "cpo": "n_steps:64 batch_size:64"}


def pages() -> list[str]:
    """Every page whose commands must run: README.md, ``docs/*.md`` and ``docs/investigations/*.md``."""
    docs = sorted((REPO_ROOT / "docs").glob("*.md")) + sorted((REPO_ROOT / "docs" / "investigations").glob("*.md"))
    return ["README.md", *(str(path.relative_to(REPO_ROOT)) for path in docs)]


def readme_blocks(path: Path = README) -> list[tuple[str, str]]:
    """The fenced code blocks of a markdown file, as ``(language, code)`` in order (language ``""`` when none)."""
    text = path.read_text(encoding="utf-8")
    return [
        (info.strip().split(" ")[0] if info.strip() else "", code)
        for info, code in re.findall(r"^```([^`\n]*)\n(.*?)^```[ \t]*$", text, flags=re.MULTILINE | re.DOTALL)
    ]


def is_run(language: str) -> bool:
    """
    :param language: A fence's language.
    :return: Whether its block is run; an unknown or missing language is an error.
    """
    if language in RUN_LANGUAGES:
        return True
    if language in NOT_RUN_LANGUAGES or (language.startswith("{") and language.endswith("}")):
        return False
    raise ValueError(
        f"fence language {language!r} is neither run ({sorted(RUN_LANGUAGES)}) nor marked as not run "
        f"({sorted(NOT_RUN_LANGUAGES)} or a MyST directive)"
    )


def python_snippet(code: str) -> str:
    """A page's Python snippet with :data:`PYTHON_BUDGETS` applied."""
    for pattern, replacement in PYTHON_BUDGETS:
        code = re.sub(pattern, replacement, code)
    return code


def shell_command(line: str) -> str | None:
    """
    A page's shell line with tiny budgets, or None when it is not run here.

    ``pip install`` steps and the test command are dropped; the example scripts get ``--steps 300``;
    RL Zoo commands get ``-n 64``, evaluations every 32 steps, 2 trials, and tiny algorithm settings;
    a cost limit of the tuning example becomes 1e9 (a 64-step trial's cost is a matter of chance);
    ``python -m experiments.run`` gets ``--dry-run``. ``python -m experiments.report`` rewrites the committed tables
    and is refused here: show it in a ``console`` block or inline.
    """
    parts = [part.strip() for part in line.split("&&")]
    parts = [
        part for part in parts if not re.match(r"python3? -m (pip|pytest)\b", part) and not part.startswith("tensorboard")
    ]
    if not parts:
        return None
    command = " && ".join(parts)
    if re.search(r"-m experiments\.report\b", command):
        raise ValueError(f"{line!r} rewrites the committed result tables; show it in a console block or inline")
    if re.search(r"-m experiments\.run\b", command):
        command = re.sub(r"(-m experiments\.run\b[^;&|]*?)(\s*(?:$|[;&|]))", r"\1 --dry-run\2", command, count=1)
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


def test_blocks_are_found_and_every_one_is_handled():
    blocks = readme_blocks()
    assert {language for language, _ in blocks} <= {"python", "bash", "text"}
    assert sum(language == "python" for language, _ in blocks) >= 3
    assert any("rl_zoo3.train" in code for language, code in blocks if language == "bash")
    assert shell_command('python3 -m pip install torch==2.13.0 && python3 -m pip install -e ".[tests]"') is None
    assert shell_command("python3 -m pip install x && python3 -m pytest -q tests") is None
    zoo = shell_command("python -m rl_zoo3.train --algo lcpo --env CartPoleSafe-v0 -n 20000 --eval-freq 5000")
    assert zoo is not None and "-n 64 " in zoo and "--eval-freq 32" in zoo and "-params n_steps:64" in zoo
    run = shell_command("python -m experiments.run offpolicy-cartpole-final --seeds 0 1 --jobs 2")
    assert run == "python -m experiments.run offpolicy-cartpole-final --seeds 0 1 --jobs 2 --dry-run"
    with pytest.raises(ValueError, match="console block"):
        shell_command("python -m experiments.report --runs runs")


def test_fence_languages_are_run_or_marked_as_not_run():
    assert is_run("python") and is_run("bash")
    assert not is_run("console") and not is_run("text") and not is_run("{toctree}")
    with pytest.raises(ValueError, match="neither run"):
        is_run("")
    with pytest.raises(ValueError, match="neither run"):
        is_run("pyhton")
    # Every page's fences are one or the other (an unmarked fence would be skipped without anyone deciding so).
    for page in pages():
        for language, _ in readme_blocks(REPO_ROOT / page):
            try:
                is_run(language)
            except ValueError as error:
                pytest.fail(f"{page}: {error}")


def test_readme_test_command_is_the_one_ci_runs():
    """README's test command is, word for word, the pytest line of .ci/run."""
    ci_lines = [line.strip() for line in CI_SCRIPT.read_text(encoding="utf-8").splitlines()]
    ci_pytest = [line for line in ci_lines if re.match(r"python3? -m pytest\b", line)]
    assert len(ci_pytest) == 1, ci_pytest
    readme_commands = [
        part.strip()
        for language, code in readme_blocks()
        if language == "bash"
        for line in shell_lines(code)
        for part in line.split("&&")
    ]
    assert ci_pytest[0] in readme_commands, (ci_pytest[0], readme_commands)


def test_readme_fits_a_two_minute_read():
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 160
    assert len(text.split()) <= 1400


#: What a page leaves in the folder where it ran (pages not named here: nothing checked).
WRITES = {
    "README.md": ("tb", "lsac_halfcheetah.zip", "rec/lsac/seed0.csv", "recovery.pdf", "curves.png"),
    "docs/evaluation.md": ("logs/sac/CartPoleSafe-v0_1/evaluations.npz", "curves.png", "curves.pdf", "recovery.png"),
    "docs/rl_zoo.md": ("logs/lsac/CartPoleSafe-v0_1", "halfcheetah.png", "study.db"),
}


def test_pages_include_every_docs_page():
    found = pages()
    assert "README.md" in found and "docs/results.md" in found
    assert any(page.startswith("docs/investigations/") for page in found)
    assert set(WRITES) <= set(found)


@pytest.mark.parametrize("page", pages())
def test_page_runs_as_written_with_tiny_budgets(page, tmp_path):
    matplotlib.use("Agg")
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", MPLBACKEND="Agg")
    env["PATH"] = os.pathsep.join([os.path.dirname(sys.executable), env.get("PATH", "")])
    # `python -m experiments.<tool>` is run from the repository root in the docs; here from the temporary folder.
    env["PYTHONPATH"] = os.pathsep.join([str(REPO_ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    namespace: dict[str, object] = {"__name__": "__readme__"}
    for language, code in readme_blocks(REPO_ROOT / page):
        if not is_run(language):
            continue
        if language == "python":
            snippet = python_snippet(code)
            try:
                exec(compile(snippet, f"{page} snippet", "exec"), namespace)
            except Exception as exc:  # pragma: no cover - the message is the point
                pytest.fail(f"{page} snippet failed: {type(exc).__name__}: {exc}\n{snippet}")
            continue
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
    for written in WRITES.get(page, ()):
        assert (tmp_path / written).exists(), written
