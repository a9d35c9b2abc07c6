"""The twin: PyBullet xArm7 with an optical tactile sensor pressing Braille plates (issue: the twin)."""
