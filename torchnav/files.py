"""torchnav's file helpers: atomic writes and checked reads (layer 0, beside :mod:`torchnav.errors`).

Every file torchnav writes goes through :func:`atomic_save` (torch objects: pools, checkpoints) or
:func:`atomic_write_text` / :func:`atomic_write_json` (map files, run configs): the bytes go to a
temporary file in the target's folder, which is then renamed over the target, so a crash never leaves
half a file. The file gets the mode of any file the user creates (``0o666`` less the umask), as the
TensorBoard event files beside it do. :func:`read_torch_file` reads a torch file back and turns every
way it can fail into one :class:`~torchnav.errors.ConfigError` line naming the file.
:func:`check_out` refuses an output path that cannot be written before any work is done, and
:func:`config_file` finds the run or sweep file that ``--config`` names. Tested in ``tests/test_files.py``.
"""

from __future__ import annotations

import json
import os
import uuid
from pathlib import Path
from typing import Callable

from torchnav.errors import ConfigError

#: the run files and sweep files shipped inside the package (package data)
CONFIGS = Path(__file__).resolve().parent / "configs"


def builtin_configs(kind: str = "run") -> dict[str, Path]:
    """The files shipped in :data:`CONFIGS` (``torchnav/configs/NAME.toml``), by name: the run files
    (``kind="run"``: ``paper``, ``quick``, ...), or the sweep files (``kind="sweep"``, named
    ``sweep*.toml``)."""
    return {f.stem: f for f in sorted(CONFIGS.glob("*.toml")) if f.stem.startswith("sweep") == (kind == "sweep")}


def _atomic_write(path, write: Callable, mode: str) -> Path:
    """Call ``write(f)`` on a temporary file (opened with ``mode``) in ``path``'s folder, then rename it to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.{uuid.uuid4().hex}.tmp"
    # os.open applies the umask to 0o666, as open() does (tempfile.mkstemp would make it 0o600)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
    try:
        with os.fdopen(fd, mode) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_save(obj, path) -> Path:
    """``torch.save`` to a temporary file in the same folder, then rename: a crash never leaves half a file."""
    import torch  # local: the CLI's parser and --help load this module without torch

    return _atomic_write(path, lambda f: torch.save(obj, f), "wb")


def atomic_write_text(text: str, path) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically, as :func:`atomic_save` does."""
    return _atomic_write(path, lambda f: f.write(text), "w")


def atomic_write_json(obj, path, indent: int = 2) -> Path:
    """Write ``json.dumps(obj, indent=indent)`` to ``path`` atomically."""
    return atomic_write_text(json.dumps(obj, indent=indent), path)


def check_out(path, field: str, folder: bool) -> Path:
    """Refuse an output path that cannot be written, before any work is done: a folder (``folder``) that
    exists as a file, a file name that is a folder or whose folder does not exist (a folder to write
    into is created, with its parents), or a path under a file (``/dev/null/x``) or under a folder this
    user cannot write. Raises ConfigError naming ``field``; returns ``Path(path)``."""
    path = Path(path)
    if folder and path.exists() and not path.is_dir():
        raise ConfigError(field, f"{path} exists and is not a folder (expected a folder to write into)")
    if not folder and path.is_dir():
        raise ConfigError(field, f"{path} is a folder (expected a file name)")
    if not folder and not path.parent.is_dir():
        what = "is not a folder" if path.parent.exists() else "does not exist"
        raise ConfigError(field, f"cannot write {path}: {path.parent} {what} (expected a file in an existing folder)")
    above = path if folder else path.parent
    while not above.exists() and above != above.parent:
        above = above.parent
    if not above.is_dir():
        raise ConfigError(field, f"cannot write {path}: {above} is not a folder")
    if not os.access(above, os.W_OK):
        raise ConfigError(field, f"cannot write {path}: {above} is not writable")
    return path


def config_file(arg: str | None, default: str, kind: str = "run") -> Path:
    """The file ``--config`` names: none, the built-in ``default``; a built-in name (``paper``,
    ``quick``, ...; ``kind`` as in :func:`builtin_configs`), the packaged file; anything else, a path
    (a bare word that is neither raises ConfigError listing the built-in names)."""
    builtin = builtin_configs(kind)
    if arg is None or arg in builtin:
        return builtin[arg or default]
    path = Path(arg)
    if path.suffix != ".toml" and "/" not in arg and os.sep not in arg and not path.exists():
        raise ConfigError("--config", f"unknown {'sweep ' if kind == 'sweep' else ''}config {arg!r} (expected a TOML "
                          f"file or a built-in name: {', '.join(builtin)})")
    return path


def read_torch_file(path, what: str, fmt) -> dict:
    """Read a torchnav file written by :func:`atomic_save` and check its ``format`` tag (``fmt``: one
    tag, or a tuple of accepted tags).

    Anything else (a missing file, a folder, a text file, a picture, a truncated or foreign torch
    file) raises ConfigError with one line naming ``path`` and what was expected (``what``).
    """
    path = Path(path)
    if not path.exists():
        raise ConfigError(what, f"no such {what} file: {path}")
    if not path.is_file():
        raise ConfigError(what, f"{path} is not a file (expected a torchnav {what} file)")
    import torch

    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # truncated, not a torch file at all, or a pickle with foreign objects
        raise ConfigError(what, f"cannot read {path}: not a torchnav {what} file (truncated, or another format)") from None
    if not isinstance(obj, dict) or obj.get("format") not in ((fmt,) if isinstance(fmt, str) else tuple(fmt)):
        raise ConfigError(what, f"{path} is not a torchnav {what} file")
    return obj


__all__ = ["atomic_save", "atomic_write_json", "atomic_write_text", "builtin_configs", "check_out", "config_file",
           "read_torch_file"]
