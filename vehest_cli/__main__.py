"""``python -m vehest_cli``: the same as the ``vehest`` command."""

from .cli import main

if __name__ == "__main__":
    main()
