"""The Hydra side of every console script: schemas, typed configs, output folders and a thin ``main``.

Every app follows one pattern::

    # <stage>/config.py
    @dataclass
    class FooAppConfig: ...
    register_schema("foo_schema", FooAppConfig)     # conf/foo.yaml lists foo_schema first in its defaults

    # <stage>/cli.py
    def _run(app: FooAppConfig, out: Path) -> None:  # library call + the lines a user reads
        ...
    main = hydra_main("foo", FooAppConfig, _run, __name__)

Library code, not a CLI: nothing here parses arguments until ``main()`` is called.
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

from hydra.core.config_store import ConfigStore
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

T = TypeVar("T")
log = logging.getLogger(__name__)


@dataclass
class RunConfig:
    """What every app's config starts with: where it writes, its seed, whether it shows progress bars.

    ``out_dir``: ``null`` writes into Hydra's run (or sweep) directory; a relative path is relative
    to the launch directory. ``seed`` seeds every random stream of the run (``SeedSequence``).
    ``overwrite``: replace what ``out_dir`` holds when it is another config's run (see
    :mod:`common.stamp`; without it such a re-run stops and names the fields that differ).
    """

    out_dir: str | None = None
    seed: int = 0
    progress: bool = True
    overwrite: bool = False

    def __post_init__(self) -> None:
        if self.seed < 0:
            raise ValueError(f"seed={self.seed}: must be >= 0")


def register_schema(name: str, node: type) -> None:
    """Store an app's structured config in Hydra's ConfigStore under the name its YAML lists."""
    ConfigStore.instance().store(name=name, node=node)


def to_object(cfg: DictConfig, kind: type[T]) -> T:
    """Build the structured config (running every ``__post_init__`` check).

    Raises:
        ValueError: with the validator's message (OmegaConf wraps it; we unwrap it).
    """
    try:
        obj = OmegaConf.to_object(cfg)
    except OmegaConfBaseException as exc:
        cause = exc.__cause__ or exc
        raise ValueError(str(cause).split("\n")[0] if exc.__cause__ else str(exc)) from None
    if not isinstance(obj, kind):
        raise TypeError(f"config is a {type(obj).__name__}, expected {kind.__name__}")
    return obj


def resolve_path(path: str | Path) -> Path:
    """A user-given path: absolute as given, else relative to the launch directory (Hydra keeps the cwd)."""
    p = Path(path)
    return p if p.is_absolute() else Path(os.getcwd()) / p


def output_dir(out_dir: str | None) -> Path:
    """``out_dir`` if given (relative to the launch directory), else Hydra's run/sweep directory; created."""
    path = resolve_path(out_dir) if out_dir else Path(HydraConfig.get().runtime.output_dir)
    path.mkdir(parents=True, exist_ok=True)
    return path


def hydra_main(config_name: str, schema: type[T], run: Callable[[T, Path], int | None], module: str,
               *, out_dir: Callable[[T], str | None] = lambda app: app.out_dir,
               workers: Callable[[list[str]], int] | None = None) -> Callable[[], None]:
    """The console-script ``main`` of an app: compose ``conf/<config_name>.yaml``, type it, run it.

    Args:
        config_name: the YAML in ``conf/`` (its defaults list the schema first).
        schema: the app's dataclass; ``to_object`` validates it.
        run: ``run(app, out)``: does the work and prints what a user reads; a non-zero return is the
            exit status.
        module: the CLI module's ``__name__``; Hydra names the job (its log file) after it.
        out_dir: which config field names the output folder (``None``: Hydra's run directory).
        workers: the worker processes the command line will ask for (:func:`common.workers.jobs_hint`
            of ``sys.argv[1:]``), so that their fork server starts importing before Hydra does
            (:func:`common.workers.prestart`; ≈ 2 s sooner than from ``run``).
    """
    import hydra

    def task(cfg: DictConfig) -> None:
        app = to_object(cfg, schema)
        status = run(app, output_dir(out_dir(app)))
        if status:
            raise SystemExit(status)

    task.__module__ = module  # Hydra derives the job name from the task function's module
    task.__name__ = task.__qualname__ = f"{config_name}_app"
    app = hydra.main(version_base="1.3", config_path="pkg://conf", config_name=config_name)(task)

    def main() -> None:
        """Console-script entry point."""
        if workers is not None:
            from common.workers import prestart

            prestart(workers(sys.argv[1:]))
        app()

    return main
