"""``python -m sb3_lyapunov.enjoy``: ``python -m rl_zoo3.enjoy`` with this package registered explicitly."""

from sb3_lyapunov.rl_zoo import apply_patches


def main() -> None:
    """Register this package with RL Zoo, then run the zoo's ``enjoy()``."""
    apply_patches()
    from rl_zoo3.enjoy import enjoy

    enjoy()


if __name__ == "__main__":
    main()
