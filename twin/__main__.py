"""``python -m twin`` = ``braille-press``."""

from twin.cli import main

if __name__ == "__main__":
    main()
