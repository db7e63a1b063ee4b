"""experiments/variants/*.yml: the loader of the named variants, and that every variant is one the algorithms take."""

import inspect

import pytest
from stable_baselines3 import SAC

from experiments import VARIANTS, jobs
from experiments import run as run_py
from sb3_lyapunov import CPO, LCPO, LSAC, SSAC

CLASSES = {"lsac": LSAC, "ssac": SSAC, "sac": SAC, "lcpo": LCPO, "cpo": CPO}
#: Options the package dropped (issue #26): no experiment may pass them.
REMOVED = {"fused_update", "critic_ensemble", "lyapunov_baseline", "decrease_horizon", "constraint_weighting"}


@pytest.fixture()
def variants_folder(tmp_path, monkeypatch):
    """An empty variants folder in place of experiments/variants/ (the loader's cache is cleared around the test)."""
    monkeypatch.setattr(jobs, "VARIANTS", tmp_path)
    jobs.load_variants.cache_clear()
    yield tmp_path
    jobs.load_variants.cache_clear()


def test_variants_read_values_bases_and_training_starts(variants_folder):
    (variants_folder / "a.yml").write_text(
        "algo: lsac\n"
        "variants:\n"
        "  plain: {}\n"
        "  small: {hyperparams: {lambda_init: 1e-6, lyapunov_output: softplus, target_actor: true}}\n"
        "  starts: {base: a/small, hyperparams: {lambda_init: 80.0}, train_env_kwargs: {reset_x_range: 2.4}}\n"
    )
    (variants_folder / "b.yml").write_text("variants:\n  other: {base: a/starts, algo: ssac}\n")
    a = jobs.load_variants("a")
    assert list(a) == ["plain", "small", "starts"] and a["plain"] == jobs.Variant("lsac")
    # 1e-6 (no dot) is a float, as in Python; the values become the zoo's -params source.
    assert a["small"].hyperparams == (("lambda_init", "1e-06"), ("lyapunov_output", "'softplus'"), ("target_actor", "True"))
    assert a["small"].kwargs == {"lambda_init": 1e-6, "lyapunov_output": "softplus", "target_actor": True}
    assert a["starts"].kwargs["lambda_init"] == 80.0 and list(a["starts"].kwargs) == list(a["small"].kwargs)
    assert a["starts"].train_env_kwargs == (("reset_x_range", 2.4),)
    other = jobs.load_variants("b")["other"]
    assert other.algo == "ssac" and other.hyperparams == a["starts"].hyperparams, "a base from another file"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("variants:\n  v: {hyperparams: {x: 1}}\n", r"bad\.yml, variant 'v': no algorithm"),
        ("variants:\n  v: {algo: lsac, hyperparam: {x: 1}}\n", r"variant 'v': unknown key\(s\) hyperparam; a variant has"),
        ("algo: lsac\nvariant: {}\n", r"expected a mapping with a 'variants' mapping"),
        ("algo: lsac\nseeds: 3\nvariants: {}\n", r"unknown key\(s\) seeds; a variants file has algo, variants"),
        ("variants:\n  v: {base: bad/w}\n", r"base 'bad/w' is not a variant of bad\.yml before it \(variants: none\)"),
    ],
)
def test_bad_variants_files_are_named(variants_folder, text, message):
    (variants_folder / "bad.yml").write_text(text)
    with pytest.raises(ValueError, match=message):
        jobs.load_variants("bad")


def test_a_missing_variants_file_lists_the_sets(variants_folder):
    (variants_folder / "there.yml").write_text("variants: {}\n")
    with pytest.raises(FileNotFoundError, match=r"no variants file .*nowhere\.yml \(variant sets: there\)"):
        jobs.load_variants("nowhere")


@pytest.mark.parametrize("name", sorted(path.stem for path in VARIANTS.glob("*.yml")))
def test_every_variant_sets_only_parameters_of_its_algorithm(name):
    for label, variant in jobs.load_variants(name).items():
        parameters = inspect.signature(CLASSES[variant.algo].__init__).parameters
        unknown = sorted(set(variant.kwargs) - set(parameters))
        assert not unknown, f"{name}.yml, {label}: {unknown} are not parameters of {CLASSES[variant.algo].__name__}"


def test_no_experiment_passes_a_removed_option():
    for name in run_py.EXPERIMENTS:
        for job in run_py.build_jobs(name, 1000, None, False):
            assert not REMOVED & set(dict(job.hyperparams)), (name, job.group)
            assert not any(option in source for option in REMOVED for _, source in job.hyperparams), (name, job.group)
