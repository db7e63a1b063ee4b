"""
``python -m sb3_lyapunov.train``: ``python -m rl_zoo3.train`` with this package registered explicitly.

It takes exactly the zoo's arguments; use it where the start-up hook does not run or only warned
(see docs/rl_zoo.md).
"""

from sb3_lyapunov.rl_zoo import apply_patches


def main() -> None:
    """Register this package with RL Zoo, then run the zoo's ``train()``."""
    apply_patches()
    from rl_zoo3.train import train

    train()


if __name__ == "__main__":
    main()
