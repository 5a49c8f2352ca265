"""Files the package writes: atomic, unique writes, fail-fast output checks, and model cards' file hashes.

Every write goes to a temp file with a unique name in the target's own folder, is flushed to disk,
then ``os.replace``-d onto the final name: a reader sees the old file or the new one, never half of
either, and two writers to the same path never share a temp file (the last to finish wins, whole).
``tempfile`` makes the unique name; we only add the same-folder rule, the permissions a plain
``open`` would give, and the clean-up on failure.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO, Any

from ttrobot.errors import InputError, ModelError

_SHA256 = re.compile(r"^[0-9a-f]{64}$")


def _default_mode() -> int:
    """The permission bits ``open(path, "w")`` would give (mkstemp's are 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


_MODE = _default_mode()


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a unique temp path beside ``path``; on a clean exit it replaces ``path``, else it is removed.

    For writers that take a path (``savefig``, ``safetensors``, ``pyarrow``). The temp name keeps
    ``path``'s suffix, so writers that infer the format from it still do. Parents are made.
    """
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=final.parent, prefix=f".{final.name}.", suffix=f".tmp{final.suffix}")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, _MODE)
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w", **kwargs: Any) -> Iterator[IO[Any]]:
    """``open`` for writing, atomically: the file appears under ``path`` whole, when the block ends cleanly."""
    if "w" not in mode:
        raise ValueError(f"atomic_open writes whole files; mode {mode!r} has no 'w'")
    if "b" not in mode:
        kwargs.setdefault("encoding", "utf-8")
    with atomic_path(path) as tmp, open(tmp, mode, **kwargs) as f:
        yield f


def write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    write_bytes(path, text.encode("utf-8"))


def write_json(path: str | Path, obj: Any, *, indent: int = 2, **kwargs: Any) -> None:
    """Write ``obj`` as JSON (with a final newline) to ``path`` atomically."""
    write_text(path, json.dumps(obj, indent=indent, **kwargs) + "\n")


# ------------------------------------------------------------------------------------------------
# Fail fast: is an output path writable, before any work?
# ------------------------------------------------------------------------------------------------


def _named(flag: str, p: Path) -> str:
    return f"{flag} {p}" if flag else str(p)


def _nearest_existing(p: Path) -> Path:
    q = p
    while not q.exists() and q != q.parent:
        q = q.parent
    return q


def _probe(folder: Path, shown: Path, flag: str) -> None:
    """InputError unless a file can be made in ``folder`` (made and removed: ``os.access`` believes root)."""
    try:
        fd, name = tempfile.mkstemp(dir=folder, prefix=".ttrobot-probe.")
    except OSError as exc:
        raise InputError(f"{_named(flag, shown)}: cannot write in {folder} ({exc.strerror}); choose a writable place") from None
    os.close(fd)
    os.unlink(name)


def check_output_file(path: str | Path, *, flag: str = "--out", suffix: str | None = None) -> Path:
    """``path`` if a file can be written there, else InputError saying why (checked before any work).

    Refused: a wrong ``suffix``, an existing directory at ``path``, a parent that is a file, a folder
    where this user cannot create files (also ``/proc`` and read-only mounts, found by trying).
    """
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{_named(flag, p)} is a directory; give a file name (e.g. {p / ('out' + (suffix or ''))})")
    if suffix is not None and p.suffix != suffix:
        raise InputError(f"{_named(flag, p)} must end in {suffix}")
    base = _nearest_existing(p.parent)
    if not base.is_dir():
        raise InputError(f"{_named(flag, p)}: {base} is a file, not a folder; choose another path")
    _probe(base, p, flag)
    if p.exists() and not os.access(p, os.W_OK):
        raise InputError(f"{_named(flag, p)} exists and is read-only; remove it or choose another path")
    return p


def check_output_dir(path: str | Path, *, flag: str = "--out") -> Path:
    """``path`` if it is (or can be made as) a folder this user can write in, else InputError."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(f"{_named(flag, p)} is a file; give a folder")
    base = _nearest_existing(p)
    if not base.is_dir():
        raise InputError(f"{_named(flag, p)}: {base} is a file, not a folder; choose another path")
    _probe(base, p, flag)
    return p


# ------------------------------------------------------------------------------------------------
# Model cards: every file of a model, with its hash
# ------------------------------------------------------------------------------------------------


def sha256_file(path: str | Path) -> str:
    """Hex SHA-256 of a file, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_model_card(model_dir: str | Path, *, fmt: str, what: str, kind: str, train: str) -> dict[str, Any]:
    """The JSON card (``card.json``) of the model in ``model_dir``: ModelError if it is missing, damaged or of another format.

    ``what`` names the model in the messages (``"aim planner"``), ``kind`` its card (``"an aim planner"``), ``train``
    the command that makes one (without ``--out``).
    """
    d = Path(model_dir)
    path = d / "card.json"
    if not path.is_file():
        raise ModelError(f"no {what} in {d} (no card.json); train one with `{train} --out {d}`")
    try:
        card = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ModelError(f"{path} is damaged (not valid JSON: {exc}); train the {what} again") from None
    if not isinstance(card, dict) or card.get("format") != fmt:
        got = card.get("format") if isinstance(card, dict) else None
        raise ModelError(f"{path} is not {kind} card (format {got!r}, expected {fmt!r}); train the {what} again")
    return card


def card_files(model_dir: str | Path, names: list[str]) -> dict[str, str]:
    """``{file name: sha256}`` of the files ``names`` in ``model_dir`` (a card's ``files`` entry)."""
    d = Path(model_dir)
    return {n: sha256_file(d / n) for n in sorted(names)}


def check_card_files(card: Mapping[str, Any], model_dir: str | Path, required: list[str], *, retrain: str) -> None:
    """ModelError unless the card lists every file of the model with a SHA-256 that matches the file.

    ``required``: the files this loader reads; each must be listed. Every listed file must exist and
    hash to its entry. ``retrain`` is the command that makes the model again (for the message).
    """
    d = Path(model_dir)
    files = card.get("files")
    if not isinstance(files, dict) or not files:
        raise ModelError(f"the card in {d} does not list the model's files and their SHA-256 (\"files\"), so they "
                         f"cannot be checked; train the model again ({retrain})")
    for name, digest in files.items():
        if not isinstance(name, str) or "/" in name or "\\" in name or name in ("", ".", "..") \
                or not isinstance(digest, str) or not _SHA256.match(digest):
            raise ModelError(f"the card in {d} has a malformed files entry {name!r}: {digest!r}; train the model again ({retrain})")
    missing = [n for n in required if n not in files]
    if missing:
        raise ModelError(f"the card in {d} does not list {missing[0]}, which the model needs; train the model again ({retrain})")
    for name, digest in files.items():
        p = d / name
        if not p.is_file():
            raise ModelError(f"{p} is missing; train the model again ({retrain})")
        if sha256_file(p) != digest:
            raise ModelError(f"{p} is damaged or foreign (its SHA-256 is not the one in the card); "
                             f"train the model again ({retrain})")
