"""``python -m expert`` = ``braille-collect``."""

from expert.cli import main

if __name__ == "__main__":
    main()
