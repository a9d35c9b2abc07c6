"""``python -m plates`` = ``braille-plates``."""

from plates.cli import main

if __name__ == "__main__":
    main()
