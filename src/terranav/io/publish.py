"""Publish an output folder as a whole: :func:`output_folder`.

A run writes many files (``solution.csv``, ``metrics.json``, ``report.html``, figures). Each
file written atomically is not enough: a run killed half-way, or two runs into one folder,
leave a folder mixing files of different runs. :func:`output_folder` makes the folder the
unit of publication:

1. **lock** -- ``.<name>.terranav-lock`` beside the target holds an exclusive ``flock`` for
   the whole run and the holder's pid (for the message). The kernel drops the lock when
   the holder dies (also under ``kill -9``), so a dead holder's lock file is simply taken
   over; a living holder makes a second run fail at once with one line (``InputError``).
2. **recover and clean** (under the lock, so nothing found belongs to a live run): a target
   missing while a ``.terranav-retired-<name>-<runid>`` folder exists (a kill in the middle
   of the fallback swap, step 5) gets that folder back; then every
   ``.terranav-staging-<name>-<runid>`` and ``.terranav-retired-<name>-<runid>`` folder
   beside the target that carries terranav's staging marker or manifest is removed (the
   remains of dead runs, with their hidden ``*.tmp`` files).
3. **check the target** -- it must be a folder (or not exist), must not be the current
   folder or one of its parents, must not hold an input of the run (``protect``), and may
   hold only what terranav wrote there: the files listed in its ``terranav-manifest.json``
   and stale temporaries of terranav's atomic writer (``.NAME.xxxxxxxx.tmp``). Anything
   else (a user's file, an output of an older terranav without manifest) makes the run
   refuse with one line naming the files: terranav replaces its output folder as a whole
   and never deletes a file it did not write.
4. **stage** -- everything is written into ``.terranav-staging-<name>-<runid>/`` beside the
   target (same file system). At the end a ``terranav-manifest.json`` (run id, command,
   version, time, every file's size and SHA-256) is written into it.
5. **publish** -- the staging folder and the target are swapped in one
   ``renameat2(RENAME_EXCHANGE)`` system call (Linux >= 3.15): at every instant the target
   path names either the complete old folder or the complete new one. The old content,
   now at the staging path, is then removed (a kill during that removal leaves it for
   step 2 of the next run). A new target is published with one ``rename``. Where the
   exchange is not supported (other systems, some file systems) the old folder is first
   renamed to ``.terranav-retired-<name>-<runid>`` and the new one renamed in; a kill
   between the two renames leaves no target for that moment, which the next run repairs
   (step 2) by renaming the retired (complete, old) folder back.

A failure or ``KeyboardInterrupt`` inside the ``with`` block removes the staging folder and
leaves the target untouched. Names longer than 120 bytes appear in the lock and staging
names cut to 60 bytes plus a digest (a file name may have 255 bytes). POSIX only
(``fcntl``); the swap needs the parent folder to be writable.
"""

from __future__ import annotations

import ctypes
import errno
import hashlib
import json
import os
import re
import shutil
import time
import uuid
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from ..core.exceptions import InputError

__all__ = ["MANIFEST", "output_folder", "safe_name", "Staging", "read_manifest", "verify_folder",
           "check_out_folder", "make_out_folder"]

MANIFEST = "terranav-manifest.json"     #: the list of what terranav wrote into an output folder
_STAGE_MARK = ".terranav-staging"       #: marker file inside a staging folder (removed at publication)
_STAGING = ".terranav-staging-"
_RETIRED = ".terranav-retired-"
_RUN_ID = re.compile(r"[0-9a-f]{12}")
#: temporaries of io._common.atomic_path: "." + name + "." + 8 characters of mkstemp + ".tmp"
_ATOMIC_TMP = re.compile(r"\..+\.[a-z0-9_]{8}\.tmp")


def safe_name(name: str, max_len: int = 100) -> str:
    """``name`` made a harmless single folder/file name component.

    Every character outside ``A-Z a-z 0-9 . _ -`` becomes ``_`` (so no ``/``, ``\\``,
    NUL or control character survives), leading dots are replaced (no ``..`` and no
    hidden names) and the result is cut to ``max_len`` characters; an empty result is
    ``"run"``.
    """
    s = re.sub(r"[^A-Za-z0-9._-]", "_", str(name))
    s = re.sub(r"^\.+", lambda m: "_" * len(m.group()), s)[:max_len]
    return s or "run"


def check_out_folder(out) -> Path:
    """Check, before any work, that ``out`` is a folder or can be created as one.

    For the commands that write a few files into a folder that may hold other files
    (``allan``, ``calibrate``, ``budget``, ``tune``, ``batch``): each of their files is written
    atomically, the folder is not published as a whole. Raises ``InputError`` (one line)
    when ``out`` or one of its parents is an existing file.
    """
    out = Path(out)
    p = Path(os.path.abspath(out.expanduser()))
    if p.exists() and not p.is_dir():
        raise InputError("exists and is not a folder; --out names the output folder", str(out))
    for a in p.parents:
        if a.exists():
            if not a.is_dir():
                raise InputError(f"cannot create the output folder: {a} is a file", str(out))
            break
    return out


def make_out_folder(out) -> Path:
    """:func:`check_out_folder`, then create ``out`` (``InputError`` when that fails)."""
    out = check_out_folder(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the output folder: {exc.strerror or exc}", str(out)) from None
    return out


@dataclass
class Staging:
    """The folder being written (``path``) and where it will be published (``target``)."""

    path: Path
    target: Path
    run_id: str

    def final(self, p) -> Path:
        """The published location of ``p`` (a path inside the staging folder)."""
        return self.target / Path(p).relative_to(self.path)


# --- the lock --------------------------------------------------------------------------
def _lock(lock_path: Path, target: Path, run_id: str) -> int:
    import fcntl

    while True:
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                holder = os.read(fd, 200).decode("ascii", "replace").split()
            finally:
                os.close(fd)
            pid = holder[0] if holder else "?"
            raise InputError(f"another terranav process (pid {pid}) is writing this output folder; wait for it "
                             "to finish or choose another --out", str(target)) from None
        try:                      # the file may have been unlinked by its releasing holder meanwhile
            same = os.stat(lock_path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()} {run_id}\n".encode("ascii"))
            return fd
        os.close(fd)


def _unlock(fd: int, lock_path: Path) -> None:
    try:
        os.unlink(lock_path)      # still holding the lock: nobody else owns this inode
    except FileNotFoundError:
        pass
    os.close(fd)


# --- the swap --------------------------------------------------------------------------
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap ``a`` and ``b`` atomically (``renameat2``); False where that is not supported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# --- manifests -------------------------------------------------------------------------
def _files_of(folder: Path) -> list[str]:
    out = []
    for root, dirs, files in os.walk(folder):
        dirs.sort()
        for f in sorted(files):
            out.append((Path(root) / f).relative_to(folder).as_posix())
    return out


def _sha256(p: Path) -> str:
    h = hashlib.sha256()
    with open(p, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_manifest(folder) -> dict | None:
    """The manifest of a published folder (``None`` when it has none or it is unreadable)."""
    p = Path(folder) / MANIFEST
    try:
        m = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return m if isinstance(m, dict) and isinstance(m.get("files"), dict) else None


def verify_folder(folder) -> dict:
    """Check that ``folder`` is exactly one published output: its manifest lists every file
    in it (nothing more, nothing less) with the recorded size and SHA-256. Returns the
    manifest; raises ``InputError`` naming the first difference."""
    folder = Path(folder)
    m = read_manifest(folder)
    if m is None:
        raise InputError("no readable terranav manifest", str(folder / MANIFEST))
    have = set(_files_of(folder)) - {MANIFEST}
    listed = set(m["files"])
    if have != listed:
        raise InputError(f"files differ from the manifest: extra {sorted(have - listed)}, "
                         f"missing {sorted(listed - have)}", str(folder))
    for rel, info in m["files"].items():
        p = folder / rel
        if p.stat().st_size != info.get("bytes") or _sha256(p) != info.get("sha256"):
            raise InputError(f"content differs from the manifest (run {m.get('run_id')})", str(p))
    return m


def _write_manifest(stage: Staging, command: str) -> None:
    from .. import __version__

    files = {}
    for rel in _files_of(stage.path):
        if rel in (MANIFEST, _STAGE_MARK):
            continue
        p = stage.path / rel
        files[rel] = {"bytes": p.stat().st_size, "sha256": _sha256(p)}
    m = {"terranav_output": 1, "run_id": stage.run_id, "command": command, "terranav_version": __version__,
         "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "pid": os.getpid(), "files": files}
    p = stage.path / MANIFEST
    with open(p, "w", encoding="utf-8") as f:
        f.write(json.dumps(m, indent=1) + "\n")
        f.flush()
        os.fsync(f.fileno())


# --- checks and cleaning ---------------------------------------------------------------
def _foreign_files(target: Path, limit: int = 6) -> list[str]:
    """Up to ``limit`` entries of ``target`` that terranav did not write (per its manifest);
    the walk stops there (``--out ~`` must not walk the whole home folder)."""
    if not target.exists():
        return []
    listed = set((read_manifest(target) or {}).get("files", {})) | {MANIFEST}
    foreign = []
    for root, dirs, files in os.walk(target):
        for f in files:
            rel = (Path(root) / f).relative_to(target).as_posix()
            if rel not in listed and not _ATOMIC_TMP.fullmatch(f):
                foreign.append(rel)
        for d in dirs:
            if os.path.islink(Path(root) / d):
                foreign.append((Path(root) / d).relative_to(target).as_posix())
        if len(foreign) >= limit:
            break
    return sorted(n if n.isprintable() else repr(n) for n in foreign[:limit])   # one line, whatever the names


def _ours(d: Path) -> bool:
    """A staging/retired folder terranav made: it carries the staging marker or a manifest,
    or is still empty (killed between creating it and writing the marker)."""
    if not d.is_dir() or d.is_symlink():
        return False
    try:
        empty = next(os.scandir(d), None) is None
    except OSError:
        return False
    return empty or (d / _STAGE_MARK).is_file() or read_manifest(d) is not None


def _key(name: str) -> str:
    """``name`` in the names of the lock and staging folders: long names (the limit of a
    file name is 255 bytes) are cut and completed by a digest so that these names fit."""
    if len(name.encode("utf-8", "surrogateescape")) <= 120:
        return name
    short = name.encode("utf-8", "surrogateescape")[:60].decode("utf-8", "ignore")
    return f"{short}~{hashlib.sha1(name.encode('utf-8', 'surrogateescape')).hexdigest()[:16]}"


def _leftovers(parent: Path, name: str, prefix: str) -> list[Path]:
    pat = re.compile(re.escape(prefix + _key(name) + "-") + _RUN_ID.pattern)
    try:
        entries = list(parent.iterdir())
    except OSError:
        return []
    return sorted((p for p in entries if pat.fullmatch(p.name) and _ours(p)), key=lambda p: p.stat().st_mtime)


def _remove_tree(d: Path) -> None:
    """Delete a staging/retired folder so that a kill at any moment leaves it recognisable
    (:func:`_ours`): the marker goes in first and comes out last."""
    try:
        (d / _STAGE_MARK).touch()
        for e in list(os.scandir(d)):
            if e.name == _STAGE_MARK:
                continue
            if e.is_dir(follow_symlinks=False):
                shutil.rmtree(e.path, ignore_errors=True)
            else:
                os.unlink(e.path)
        os.unlink(d / _STAGE_MARK)
        os.rmdir(d)
    except OSError:
        shutil.rmtree(d, ignore_errors=True)


def _whole(d: Path) -> bool:
    try:
        verify_folder(d)
    except (InputError, OSError):
        return False
    return not (d / _STAGE_MARK).exists()


def _recover_and_clean(target: Path) -> None:
    parent, name = target.parent, target.name
    retired = [d for d in _leftovers(parent, name, _RETIRED) if _whole(d)]
    if not target.exists() and retired:
        os.rename(retired[-1], target)        # the complete old output, put back
        _fsync_dir(parent)
    for d in _leftovers(parent, name, _STAGING) + _leftovers(parent, name, _RETIRED):
        _remove_tree(d)


def _check_place(target: Path, shown: str) -> None:
    if target.exists() and not target.is_dir():
        raise InputError("exists and is not a folder; --out names the output folder", shown)
    cwd = Path.cwd().resolve()
    if target == cwd or target in cwd.parents or not target.name:
        raise InputError("is the current folder (or holds it); terranav replaces its output folder as a whole, "
                         "choose a new or empty subfolder for --out", shown)


def _check_target(target: Path, shown: str, protect) -> None:
    _check_place(target, shown)
    for p in protect:
        if p is None:
            continue
        rp = Path(p).resolve()
        if rp == target or target in rp.parents:
            raise InputError(f"holds an input of this run ({p}); choose another --out", shown)
    foreign = _foreign_files(target)
    if foreign:
        more = " and more" if len(foreign) > 5 else ""
        why = ("has no terranav manifest" if read_manifest(target) is None
               else "lists files terranav wrote, and these are not among them")
        raise InputError(f"holds files terranav did not write ({', '.join(foreign[:5])}{more}; the folder {why}); "
                         "terranav replaces its output folder as a whole and never deletes other files: move them "
                         "away or choose another --out", shown)


# --- the context manager ---------------------------------------------------------------
@contextmanager
def output_folder(target, *, command: str = "", protect=()):
    """Write an output folder into a staging folder and publish it whole (module docstring).

    Parameters
    ----------
    target : str or Path
        The output folder (created with its parents; an existing terranav output is
        replaced as a whole).
    command : str
        What produced it (recorded in the manifest).
    protect : iterable of path
        Files that must not lie inside ``target`` (the run's inputs).

    Yields
    ------
    Staging
        ``path``: the folder to write into; ``target``; ``run_id``.

    Raises
    ------
    InputError
        The target is a file, the current folder, holds an input or files terranav did
        not write, or another process is writing it.
    """
    shown = str(target)
    target = Path(os.path.abspath(Path(target).expanduser()))
    if target.is_symlink() and target.is_dir():
        target = target.resolve()
    target = target.parent.resolve() / target.name
    _check_place(target, shown)
    check_out_folder(shown)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the folder that holds the output: {exc.strerror or exc}",
                         str(target.parent)) from None
    run_id = uuid.uuid4().hex[:12]
    lock_path = target.parent / f".{_key(target.name)}.terranav-lock"
    try:
        fd = _lock(lock_path, target, run_id)
    except OSError as exc:
        raise InputError(f"cannot lock the output folder: {exc.strerror or exc}", shown) from None
    try:
        _recover_and_clean(target)
        _check_target(target, shown, protect)
        stage = Staging(target.parent / f"{_STAGING}{_key(target.name)}-{run_id}", target, run_id)
        try:
            stage.path.mkdir()
            (stage.path / _STAGE_MARK).write_bytes(b"")
        except OSError as exc:
            _remove_tree(stage.path)
            raise InputError(f"cannot create the staging folder beside the output: {exc.strerror or exc}",
                             shown) from None
        try:
            yield stage
            _publish(stage, command, shown)
        except BaseException:
            _remove_tree(stage.path)
            raise
    finally:
        _unlock(fd, lock_path)


def _publish(stage: Staging, command: str, shown: str) -> None:
    target = stage.target
    _write_manifest(stage, command)
    os.unlink(stage.path / _STAGE_MARK)
    _fsync_dir(stage.path)
    foreign = _foreign_files(target)          # anything a user put there during the run
    if foreign:
        raise InputError(f"files appeared in the output folder during the run ({', '.join(foreign[:5])}); "
                         "the new output was not published", shown)
    if target.exists():
        if not _exchange(stage.path, target):
            retired = target.parent / f"{_RETIRED}{_key(target.name)}-{stage.run_id}"
            os.rename(target, retired)
            try:
                os.rename(stage.path, target)
            except BaseException:
                os.rename(retired, target)
                raise
            _fsync_dir(target.parent)
            _remove_tree(retired)
            return
        _fsync_dir(target.parent)
        _remove_tree(stage.path)                          # the old output, swapped out
    else:
        os.rename(stage.path, target)
        _fsync_dir(target.parent)
