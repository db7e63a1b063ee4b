"""
``python -m sb3_lyapunov.train``: RL Zoo's ``train`` with this package's algorithms registered explicitly.

Takes exactly the arguments of ``python -m rl_zoo3.train`` (``--algo lsac --env CartPoleSafe-v0 ...``).
Use it where the start-up hook does not run (``SB3_LYAPUNOV_DISABLE_ZOO_HOOK`` set, or an
environment that skips site-packages ``.pth`` files); it also shows the full traceback when the
hook could only warn.
"""

from sb3_lyapunov.rl_zoo import apply_patches


def main() -> None:
    """Register the algorithms, samplers and hyperparameter files with RL Zoo, then run its ``train()``."""
    apply_patches()
    from rl_zoo3.train import train

    train()


if __name__ == "__main__":
    main()
