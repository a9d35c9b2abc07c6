"""Loading the official liblouis Python binding from the system on purpose.

liblouis is not on PyPI. Debian ships its official binding as ``python3-louis``: a pure-ctypes
package installed into the *system* ``dist-packages``, which a virtual environment does not see.
Rather than exposing the whole system ``dist-packages`` to the venv (which would leak unrelated,
possibly incompatible system packages into it), :func:`load_louis` imports exactly one package,
``louis``, from the first of these directories that holds it:

1. ``$BRAILLE_TWIN_LOUIS_DIR`` (a directory containing ``louis/__init__.py``), if set;
2. anything already importable as ``louis`` (e.g. a venv made with ``--system-site-packages``);
3. ``/usr/lib/python3/dist-packages`` and ``/usr/local/lib/python3/dist-packages``.

The binding loads ``liblouis.so.20`` with ctypes; liblouis's own log lines (which it prints to
stderr by default) are routed into :mod:`logging` under this module's logger.
"""

from __future__ import annotations

import importlib
import importlib.util
import logging
import os
import sys
from pathlib import Path
from types import ModuleType

log = logging.getLogger(__name__)

SYSTEM_DIRS = ("/usr/lib/python3/dist-packages", "/usr/local/lib/python3/dist-packages")
INSTALL_HINT = (
    "install it with `apt-get install -y liblouis20 liblouis-data liblouis-bin python3-louis` "
    "(scripts/bootstrap.sh does this), or point BRAILLE_TWIN_LOUIS_DIR at a directory holding louis/"
)

_louis: ModuleType | None = None
_log_callback = None  # keep a reference: ctypes callbacks must outlive their registration


def _import_from(directory: str) -> ModuleType | None:
    init = Path(directory) / "louis" / "__init__.py"
    if not init.is_file():
        return None
    spec = importlib.util.spec_from_file_location("louis", init, submodule_search_locations=[str(init.parent)])
    if spec is None or spec.loader is None:
        return None
    module = importlib.util.module_from_spec(spec)
    sys.modules["louis"] = module
    try:
        spec.loader.exec_module(module)
    except Exception:
        sys.modules.pop("louis", None)
        raise
    return module


def load_louis() -> ModuleType:
    """Return the ``louis`` module, importing it once as described in the module docstring.

    Raises:
        ImportError: if no copy of the binding (or of ``liblouis.so``) can be found.
    """
    global _louis, _log_callback
    if _louis is not None:
        return _louis
    module: ModuleType | None = None
    override = os.environ.get("BRAILLE_TWIN_LOUIS_DIR")
    if override:
        module = _import_from(override)
        if module is None:
            raise ImportError(f"BRAILLE_TWIN_LOUIS_DIR={override!r} holds no louis/__init__.py; {INSTALL_HINT}")
    if module is None:
        try:
            module = importlib.import_module("louis")
        except ImportError:
            module = None
    for directory in SYSTEM_DIRS if module is None else ():
        try:
            module = _import_from(directory)
        except OSError as exc:  # the binding exists but liblouis.so does not
            raise ImportError(
                f"liblouis binding in {directory} failed to load its library: {exc}; {INSTALL_HINT}"
            ) from exc
        if module is not None:
            break
    if module is None:
        raise ImportError(f"the liblouis Python binding (module 'louis') was not found; {INSTALL_HINT}")

    @module.LogCallback
    def _to_logging(level: int, message: bytes) -> None:
        # table-compilation warnings ("Duplicate emphasis class") are noise for users: debug; errors: warning
        py_level = logging.DEBUG if level < module.LOG_ERROR else logging.WARNING
        log.log(py_level, "liblouis: %s", message.decode("utf-8", "replace"))

    _log_callback = _to_logging
    module.registerLogCallback(_log_callback)
    _louis = module
    log.debug("liblouis %s loaded from %s", module.version(), getattr(module, "__file__", "?"))
    return module
