"""
``python -m sb3_lyapunov.enjoy``: RL Zoo's ``enjoy`` with this package's algorithms registered explicitly.

Takes exactly the arguments of ``python -m rl_zoo3.enjoy`` (``--algo lsac --env CartPoleSafe-v0 -f logs/ ...``);
see :mod:`sb3_lyapunov.train` for when to prefer it to the start-up hook.
"""

from sb3_lyapunov.rl_zoo import apply_patches


def main() -> None:
    """Register the algorithms with RL Zoo, then run its ``enjoy()``."""
    apply_patches()
    from rl_zoo3.enjoy import enjoy

    enjoy()


if __name__ == "__main__":
    main()
