"""The speed scripts of benchmarks/: the ratios versions.py reads and the figure it prints; no removed option is timed."""

import pathlib
import sys

import pytest

VERSIONS = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "versions.py"

#: A stand-in for a tree's throughput.py: prints the figures of its tree in throughput.py's format.
FAKE_THROUGHPUT = """
print("HalfCheetahSafe-v0: 3 rounds x 300 steps, 1 gradient step per env step, 1 torch thread")
print("  sac              70.0 steps/s  [rounds: 70.0, 71.0, 69.0]")
print("  ratio to sac in the same round: median [min, max]")
print("    ssac/sac = {hc:.3f} [0.700, 0.900]  (ratio of medians 0.800)")
print("CartPoleSafe-v0: 3 rounds x 300 steps, 1 gradient step per env step, 1 torch thread")
print("    ssac/sac = {cp:.3f} [0.700, 0.900]  (ratio of medians 0.800)")
"""


@pytest.fixture(scope="module")
def versions(load_script):
    return load_script(VERSIONS, "benchmark_versions")


def tree(folder: pathlib.Path, hc: float, cp: float) -> str:
    (folder / "benchmarks").mkdir(parents=True)
    (folder / "benchmarks" / "throughput.py").write_text(FAKE_THROUGHPUT.format(hc=hc, cp=cp))
    return str(folder)


def test_ratios_are_read_per_environment(versions, tmp_path):
    found = versions.ratios(tree(tmp_path / "a", 0.8, 0.75), [])
    assert found == {("HalfCheetahSafe-v0", "ssac"): 0.8, ("CartPoleSafe-v0", "ssac"): 0.75}


def test_bad_trees_are_named(versions, tmp_path):
    with pytest.raises(FileNotFoundError, match=r"no benchmarks/throughput\.py"):
        versions.ratios(str(tmp_path), [])
    (tmp_path / "benchmarks").mkdir()
    (tmp_path / "benchmarks" / "throughput.py").write_text("print('no sac in --algos')")
    with pytest.raises(RuntimeError, match="include sac in --algos"):
        versions.ratios(str(tmp_path), [])


def test_after_over_before_per_pair(versions, tmp_path, monkeypatch, capsys):
    before, after = tree(tmp_path / "before", 0.8, 0.5), tree(tmp_path / "after", 0.6, 0.55)
    monkeypatch.setattr(sys, "argv", ["versions.py", "--before", before, "--after", after, "--pairs", "2", "--", "-x"])
    versions.main()
    out = capsys.readouterr().out
    assert "pair 1 (before first)" in out and "pair 2 (after first)" in out
    assert "HalfCheetahSafe-v0 ssac: 0.750 [0.750, 0.750]" in out
    assert "CartPoleSafe-v0 ssac: 1.100 [1.100, 1.100]" in out


#: Options the package dropped (issue #26): no speed variant, experiment or example may pass them.
REMOVED = ("fused_update", "critic_ensemble", "StackedMLP", "lyapunov_baseline", "decrease_horizon", "constraint_weighting")


def test_no_speed_variant_passes_a_removed_option(load_script):
    throughput = load_script(VERSIONS.parent / "throughput.py", "benchmark_throughput")

    def keys(value):
        return {key for k, v in value.items() for key in (k, *keys(v))} if isinstance(value, dict) else set()

    for name, (_, kwargs) in throughput.ALGOS.items():
        assert not keys(kwargs) & set(REMOVED), name
    root = VERSIONS.parents[1]
    for script in sorted([*root.glob("benchmarks/*.py"), *root.glob("experiments/*.py"), *root.glob("examples/*.py")]):
        text = script.read_text()
        assert not [option for option in REMOVED if option in text], script


def test_block_profile_counts_self_time_without_the_nested_blocks(load_script, monkeypatch):
    blocks = load_script(VERSIONS.parent / "profile_blocks.py", "benchmark_profile_blocks")
    clock = iter([0.0, 1.0, 3.0, 10.0, 20.0, 24.0])  # outer [0, 10] holds inner [1, 3]; outer again [20, 24]
    monkeypatch.setattr(blocks.time, "perf_counter", lambda: next(clock))
    timer = blocks.NestedTimer()
    with timer("outer"):
        pass  # disabled: not timed, the clock is not read
    timer.enabled = True
    with timer("outer"), timer("inner"):
        pass
    with timer("outer"):
        pass
    assert timer.totals == {"inner": 2.0, "outer": 8.0 + 4.0}
