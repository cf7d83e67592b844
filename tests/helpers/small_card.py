"""``python tests/helpers/small_card.py BYTES ARGS...``: the ``particles`` command with the
numpy backend's free memory faked to BYTES of "GPU memory" (a small card), in this
process alone, so that tests can run the memory checks of a decomposed run on the CPU."""
from __future__ import annotations

import sys

from particles.backends.reference import ReferenceBackend


def main() -> int:
    free = int(sys.argv[1])
    ReferenceBackend.available_memory = lambda self: (free, "GPU memory")
    from particles.cli import main as particles
    return particles(sys.argv[2:])


if __name__ == "__main__":
    sys.exit(main())
