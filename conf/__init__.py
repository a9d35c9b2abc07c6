"""Hydra configs of braille-twin, shipped as package data (apps load them as ``pkg://conf``)."""
