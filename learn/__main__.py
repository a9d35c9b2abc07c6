"""``python -m learn`` = ``braille-train``."""

from learn.cli import main

if __name__ == "__main__":
    main()
