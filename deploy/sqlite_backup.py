"""Back up and restore the service's SQLite file (docs/operations.md, "Backup and restore").

Standard library only, so it runs in the image as it is::

    python deploy/sqlite_backup.py backup  BACKUP_FILE    # safe while the service runs
    python deploy/sqlite_backup.py restore BACKUP_FILE    # only while the service is stopped
    python deploy/sqlite_backup.py verify  FILE

The database is ``--database`` (a path or a ``sqlite:///`` URL), else ``$FDT_DATABASE_URL``, else
the service's default ``sqlite:///./data/fdt.sqlite3``.

``backup`` uses SQLite's online backup API in one step: it reads one consistent snapshot inside a
single read transaction, which under WAL (DESIGN §5) never blocks the service's writer, so every
``/learn`` committed before the snapshot is in the copy and none half-written. The copy is written
to a new temporary file (made under the ``flock`` of a lock file of its own, against a second run
to the same file), checked with ``PRAGMA integrity_check``, switched to a self-contained rollback
journal file, flushed, and only then moved into place. ``restore`` checks the backup the same
way, moves the current database and its ``-wal``/``-shm`` files aside (never deletes them) and
puts the copy in their place; a stale ``-wal`` next to a restored file would corrupt it, hence
the move. Whether the service has the database open is asked before and after the swap; it must
stay stopped (the checks narrow the window in which it could start, they cannot close it).
Run as root, the tool refuses to write in, or read from, a folder another user can change
(``checked``): run it as that user, as docs/operations.md does.
"""

from __future__ import annotations

import argparse
import errno
import json
import os
import shlex
import sqlite3
import stat
import sys
import time
import urllib.parse
from collections.abc import Iterator, Mapping, Sequence
from contextlib import closing, contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path

DEFAULT_DATABASE_URL = "sqlite:///./data/fdt.sqlite3"
IMAGE_USER = (10001, 10001)
"""The user and group the image runs as (Dockerfile), who owns its ``/data``."""
SIDE_FILES = ("-wal", "-shm", "-journal")
WAL_DMS_BYTE = 128
"""The byte of the ``-shm`` file on which every connection to a WAL database holds a shared
POSIX lock while it is open (the "DMS" lock, https://sqlite.org/walformat.html §2.3.1)."""

try:
    import fcntl
except ImportError:  # not a POSIX system: the in-use check is skipped
    fcntl = None  # type: ignore[assignment]


class BackupError(RuntimeError):
    """A backup or restore that must not go ahead; the message says why."""


class HalfRestoredError(BackupError):
    """A restore that moved the old database aside but could not put the restored copy in its
    place nor the old files back; the message says where each of them is."""


@dataclass(frozen=True)
class Report:
    """What a backup, restore or verify did and found."""

    action: str
    database: str
    file: str
    integrity: str
    tables: dict[str, int]
    bytes: int
    moved_aside: tuple[str, ...] = ()


def sqlite_path(database: str) -> Path:
    """The file of a SQLite URL (``sqlite:///rel``, ``sqlite:////abs``) or a plain path.

    >>> sqlite_path("sqlite:////data/fdt.sqlite3")
    PosixPath('/data/fdt.sqlite3')
    >>> sqlite_path("sqlite:///./data/fdt.sqlite3?timeout=5")
    PosixPath('data/fdt.sqlite3')
    >>> sqlite_path("/tmp/x.sqlite3")
    PosixPath('/tmp/x.sqlite3')
    >>> try:
    ...     sqlite_path("postgresql+psycopg://fdt:s3cret@db/fdt")
    ... except BackupError as exc:
    ...     print(str(exc).split(";")[0])
    FDT_DATABASE_URL 'postgresql+psycopg://…' is not a SQLite file URL
    """
    if "://" not in database:
        return Path(database)
    scheme, _, rest = database.partition("://")
    if not scheme.startswith("sqlite"):
        raise BackupError(
            # only the scheme: the rest of the URL may hold a password (docs/configuration.md)
            f"FDT_DATABASE_URL '{scheme}://…' is not a SQLite file URL; back up PostgreSQL with "
            "pg_dump (docs/operations.md)"
        )
    # as SQLAlchemy reads it (the service's engine): the query cut off, then %XX decoded
    path = urllib.parse.unquote(rest.removeprefix("/").split("?", 1)[0])
    if not path or path == ":memory:":
        raise BackupError(f"FDT_DATABASE_URL {database!r} names no database file")
    return Path(path)


def sqlite_uri(path: Path, mode: str) -> str:
    """The ``file:`` URI of ``path`` with SQLite's open ``mode`` (https://sqlite.org/uri.html).

    The path is percent-encoded: as it is, a ``#`` or ``?`` in it would end the file name there
    (and drop the ``mode``, so SQLite would create an empty file), and a ``%41`` be decoded.

    >>> sqlite_uri(Path("/data/a#b/c%41 d?.sqlite3"), "rw")
    'file:/data/a%23b/c%2541%20d%3F.sqlite3?mode=rw'
    """
    return f"file:{urllib.parse.quote(str(path.absolute()))}?mode={mode}"


def database_from(environ: Mapping[str, str], override: str | None) -> Path:
    """``--database`` if given, else ``FDT_DATABASE_URL``, else the service default.

    An empty ``FDT_DATABASE_URL`` is refused, as the service refuses it: taken for unset, it
    backed up, or restored over, ``./data/fdt.sqlite3`` of the working folder (``/app/data``
    in the image), not the database the service was told about."""
    if not override and environ.get("FDT_DATABASE_URL") == "":
        raise BackupError(
            "FDT_DATABASE_URL is empty: set it to the service's sqlite:/// URL, or give --database"
        )
    return sqlite_path(override or environ.get("FDT_DATABASE_URL") or DEFAULT_DATABASE_URL)


def cause(error: OSError) -> str:
    """What went wrong, for a message that names the path itself: ``Permission denied``, with
    the user the tool runs as when that is the cause (the image's user is 10001)."""
    text = error.strerror or str(error)
    if error.errno in (errno.EACCES, errno.EPERM) and hasattr(os, "geteuid"):
        text += f" (the tool runs as user id {os.geteuid()})"
    return text


def open_existing(
    path: Path, role: str = "database", busy_timeout_s: float = 30.0
) -> sqlite3.Connection:
    """Connect to a database file that must already exist (never creates an empty one).

    ``role`` names the file in the refusals ("database", "backup file", "file"): a missing
    file, a folder, and a file this user cannot read are each said as such, where SQLite says
    only "unable to open database file"."""
    try:
        mode = path.stat().st_mode
    except (FileNotFoundError, NotADirectoryError):
        raise BackupError(f"{role} {str(path)!r} does not exist") from None
    except OSError as exc:
        raise BackupError(f"cannot reach {role} {str(path)!r}: {cause(exc)}") from exc
    if stat.S_ISDIR(mode):
        raise BackupError(f"{role} {str(path)!r} is a folder, not a SQLite file")
    if not stat.S_ISREG(mode):
        raise BackupError(f"{role} {str(path)!r} is not a regular file")
    try:
        os.close(os.open(path, os.O_RDONLY))
    except OSError as exc:
        raise BackupError(f"cannot read {role} {str(path)!r}: {cause(exc)}") from exc
    connection = sqlite3.connect(sqlite_uri(path, "rw"), uri=True, timeout=busy_timeout_s)
    try:
        connection.execute("PRAGMA schema_version").fetchone()
    except sqlite3.Error as exc:
        if getattr(exc, "sqlite_errorcode", None) == SQLITE_READONLY_DIRECTORY:
            connection.close()
            raise BackupError(read_only_wal_folder(path, role)) from exc
        # any other error (a file that is no database) is the caller's: verify reports it
    return connection


SQLITE_READONLY_DIRECTORY = 1544
"""SQLite's extended code for a WAL database whose folder this user cannot write: reading it
needs its ``-shm`` (and ``-wal``) file, which SQLite cannot create there; SQLite says only
"attempt to write a readonly database" (https://sqlite.org/wal.html#readonly)."""


def read_only_wal_folder(path: Path, role: str) -> str:
    """The refusal for a WAL file SQLite cannot open because its folder is read-only."""
    folder = path.parent
    try:
        mounted_read_only = bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except (OSError, AttributeError):
        mounted_read_only = False
    if mounted_read_only:
        why, remedy = "a read-only mount", "mount it writable"
    else:
        uid = f" (the tool runs as user id {os.geteuid()})" if hasattr(os, "geteuid") else ""
        why = f"not writable for this user{uid}"
        remedy = "run the tool as a user who can write that folder (the service's)"
    return (
        f"cannot read {role} {str(path)!r}: it is in WAL mode, and SQLite reads such a file only "
        f"with its '{path.name}-shm' and '{path.name}-wal' next to it, which it cannot create "
        f"in folder {str(folder)!r} ({why}); {remedy}, or copy the file, with its -wal if "
        "there is one, into a folder this user can write and name the copy"
    )


MAX_LINKS = 40
"""Symbolic links followed in one path at most, as Linux does (path_resolution(7))."""


@dataclass(frozen=True)
class Resolved:
    """A path resolved once (``resolve``), and what decided its resolved form: ``folders``,
    every folder in which a name was looked up (that of each link followed too), nearest last;
    ``entries``, each link followed and, unless its name was kept, the final file, with the
    ``lstat`` of each."""

    path: Path
    folders: tuple[Path, ...]
    entries: tuple[tuple[Path, os.stat_result], ...]


def resolve(path: Path, *, keep_name: bool = False) -> Resolved:
    """``path`` resolved as ``os.path.realpath`` does (every link, nested ones too; a missing
    part kept as it is), the one form every later step uses; ``keep_name``: only its folder, for
    a file written whose name is replaced, not followed (the backup file).

    Walking the path as given and its resolved form missed a folder holding a link reached
    through another link, which is in neither: its owner could point the link elsewhere."""
    if os.name != "posix":  # no owners to check (``checked``): the resolved form alone
        whole = Path(os.path.realpath(path.parent if keep_name else path))
        return Resolved(whole / path.name if keep_name else whole, (), ())
    # getcwd() only for a relative path: in a removed working folder it fails, and an absolute
    # path failed with it ("No such file or directory", no file named)
    whole_path = path if path.is_absolute() else Path(os.getcwd(), path)
    pending = list(whole_path.parts[1:])
    name = pending.pop() if keep_name and pending else None
    current = Path("/")
    folders: list[Path] = []
    entries: list[tuple[Path, os.stat_result]] = []
    links = 0
    while pending:
        part = pending.pop(0)
        if part in ("", "."):
            continue
        if part == "..":
            current = current.parent
            continue
        candidate = current / part
        folders.append(current)
        try:
            found = os.lstat(candidate)
        except OSError:  # missing (or through a file): kept, and said by the step that needs it
            current = candidate
            continue
        if not stat.S_ISLNK(found.st_mode):
            current = candidate
            if not pending and not keep_name:
                entries.append((candidate, found))
            continue
        links += 1
        if links > MAX_LINKS:
            raise BackupError(f"{str(path)!r}: too many levels of symbolic links")
        entries.append((candidate, found))
        target = Path(os.readlink(candidate))
        if target.is_absolute():
            current = Path("/")
        pending[:0] = target.parts[1:] if target.is_absolute() else target.parts
    if name is not None:
        folders.append(current)
        current = current / name
    return Resolved(current, tuple(dict.fromkeys(folders)), tuple(entries))


def others_can_change(found: os.stat_result) -> bool:
    """Whether another user than root can rename or remove the entries of the folder ``found``:
    not root's, or writable by its group or others and not sticky."""
    mode = found.st_mode
    return found.st_uid != 0 or bool(mode & 0o022 and not mode & stat.S_ISVTX)


def shared_folder(folders: Sequence[Path]) -> tuple[Path, os.stat_result] | None:
    """The nearest of ``folders`` (``Resolved.folders``) whose entries another user than root
    can change (``others_can_change``); None if there is none. A sticky folder of root's
    (``/tmp``) is fine: others may add entries there, not rename or remove root's."""
    for candidate in reversed(folders):
        try:
            found = os.stat(candidate)
        except OSError:  # missing: the tool creates it, inside a folder checked next
            continue
        if stat.S_ISDIR(found.st_mode) and others_can_change(found):
            return candidate, found
    return None


def tool_command(command: str) -> str:
    """This tool's command line for ``command``, runnable from any folder where there is no
    ``python``: this interpreter and this file, by their absolute paths."""
    return f"{shlex.quote(sys.executable)} {shlex.quote(os.path.abspath(__file__))} {command}"


def run_as_owner(uid: int, gid: int, command: str) -> str:
    """The advice to run the tool as user ``uid`` (group ``gid``) instead of root."""
    how = "run --rm --no-deps" if command == "restore" else "exec"  # restore: stopped
    user = "" if (uid, gid) == IMAGE_USER else f" --user {uid}:{gid}"
    as_image = "" if user else ", the image's user"
    return (
        "run the tool as that user: in Docker as docs/operations.md does, not as root "
        f"(`docker compose {how}{user} api python deploy/sqlite_backup.py {command} …`"
        f"{as_image}), else `setpriv --reuid={uid} --regid={gid} --clear-groups "
        f"{tool_command(command)} …`"
    )


def checked(
    path: Path,
    role: str,
    command: str,
    *,
    reads: bool = False,
    keep_name: bool = False,
    database: bool = False,
) -> Path:
    """``path`` resolved once (``resolve``); as root, BackupError first if another user can
    change what it names: the entries of a folder looked up on the way, or above, or one the
    tool creates (``shared_folder``), or a link followed or the file itself, another user's in a
    folder others may write (sticky: its owner may still rename it).

    ``path`` is the ``role`` file ``command`` writes, or with ``reads`` reads; ``database``: it
    is the database, whose folder the service may write through its group. Written: that user
    could swap the temporary copy for a link once it is made: SQLite (which opens by path, and
    creates its journal beside it), the change of owner and mode, and the rename into place then
    act on whatever file the link names, as root. Read: that user could put a link to a file
    only root may read (a root-owned ``0600`` SQLite file) at the name read, and root would copy
    it into a backup, or a database, that user can read. Run as that user, the tool can do no
    more than the user can."""
    found = resolve(path, keep_name=keep_name)
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        return found.path
    if reads:
        why = (
            f"put a link to any file in place of the {role}, which root would then read (and "
            "copy where that user may read it)"
        )
    else:
        why = (
            f"swap the temporary copy of the {role} for a link to any file, which root would "
            "then change"
        )
    shared = shared_folder(found.folders)
    if shared is None:
        for entry, stats in found.entries:
            try:
                writable = bool(os.stat(entry.parent).st_mode & 0o022)
            except OSError:
                continue
            if stats.st_uid != 0 and writable:
                kind = "link" if stat.S_ISLNK(stats.st_mode) else role
                raise BackupError(
                    f"{kind} {str(entry)!r} belongs to user id {stats.st_uid}, in folder "
                    f"{str(entry.parent)!r} that others may write, and the tool runs as root: "
                    f"that user could {why}; {run_as_owner(stats.st_uid, stats.st_gid, command)}"
                    "; nothing changed"
                )
        return found.path
    where, owner = shared
    mode = stat.S_IMODE(owner.st_mode)
    if owner.st_uid != 0:
        whose = f"belongs to user id {owner.st_uid}"
        remedy = run_as_owner(owner.st_uid, owner.st_gid, command)
    elif database and where == found.path.parent:
        # ``chmod go-w`` would take from the service the folder it writes through its group
        whose = f"is root's with mode {mode:04o}, writable by its group or others"
        as_owner = ""
        try:
            file = os.stat(found.path)
        except OSError:
            file = None
        if file is not None and file.st_uid != 0:
            as_owner = f" ({run_as_owner(file.st_uid, file.st_gid, command)})"
            # a sticky folder still refuses another user's file (its owner may rename it)
            remedy = f"run the tool as the user the service runs as, the database's owner{as_owner}"
        else:
            remedy = (
                f"run the tool as the user the service runs as, or make the folder sticky "
                f"(`chmod +t {shlex.quote(str(where))}`: its entries are then renamed or removed "
                "by their owners alone, and root runs there only on files of root's)"
            )
    else:
        whose = f"is root's with mode {mode:04o}, writable by its group or others"
        remedy = (
            f"take those write bits off (`chmod go-w {str(where)!r}`), or run the tool as the "
            "user the service runs as"
        )
    given = Path(os.path.abspath(path.parent))
    held_in = "" if where == given else f", on the way to {str(path)!r},"
    raise BackupError(
        f"folder {str(where)!r}{held_in} {whose}, and the tool runs as root: whoever can write "
        f"it could {why}; {remedy}; nothing changed"
    )


NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
CLOEXEC = getattr(os, "O_CLOEXEC", 0)
NONBLOCK = getattr(os, "O_NONBLOCK", 0)


@dataclass
class Claim:
    """This run's hold on its temporary copy (``claimed``): ``fd``, the descriptor it was
    created with (open until the run ends), and ``keep``: leave the copy in place when the run
    ends (the one restored copy of a restore stuck half-way)."""

    fd: int
    created: os.stat_result
    keep: bool = False

    def still_at(self, partial: Path) -> None:
        """BackupError unless ``partial`` is still the file this run created, not a link or
        another file put there since (checked just before it is renamed into place)."""
        try:
            same = os.path.samestat(os.fstat(self.fd), os.lstat(partial))
        except FileNotFoundError:
            same = False
        if not same:
            raise BackupError(
                f"{str(partial)!r} was replaced by another process while this run wrote it; "
                f"no other user should write folder {str(partial.parent)!r}; not moved into place"
            )


@contextmanager
def claimed(partial: Path, target: Path, role: str, other_run: str) -> Iterator[Claim]:
    """Create the folder of ``partial`` if missing, then ``partial`` itself, a new empty file of
    this run, while holding the lock of ``target`` (``hold``) until the run ends, when
    ``partial`` is removed (unless renamed into place, or ``keep``).

    Creating it is the check, up front, that this user can write the folder: SQLite would say
    only "unable to open database file" (a mounted ``/backups`` owned by root, the image's user
    10001), so the folder and the cause are named here instead. The lock keeps a second run to
    the same file (``other_run``, e.g. a cron backup overlapping a manual one) off this one's
    copy: each removed the other's and both failed (``attempt to write a readonly database``,
    ``disk I/O error``).

    Under the lock, whatever is at ``partial`` (a copy left by a killed run, whoever's it was)
    is removed and a new file created with ``O_EXCL | O_NOFOLLOW``: opened as it was, a symbolic
    or hard link put there by a user who can write the folder made a run as root truncate and
    overwrite the file it points to; and a killed root run's copy, which the service's user
    cannot open, stopped every later run of that user."""
    folder = partial.parent
    missing = [f for f in (folder, *folder.parents) if not os.path.lexists(f)]
    try:
        for created in reversed(missing):
            # 0755 exactly, not through the umask (under 000 a root run made drwxrwxrwx)
            try:
                os.mkdir(created, 0o755)
            except FileExistsError:  # made meanwhile (a second run, or another user): checked below
                if not created.is_dir():
                    raise
                continue
            os.chmod(created, 0o755)
        if os.name == "posix" and os.geteuid() == 0:
            # checked() may have seen some missing: one another user made since (in a sticky
            # /tmp, say, mode 0777) would let that user swap the copy for a link, as checked()
            # refuses; the folder and those above it are asked again, now that they exist
            for made in (folder, *folder.parents):
                found = os.lstat(made)
                if not stat.S_ISDIR(found.st_mode) or others_can_change(found):
                    raise BackupError(
                        f"folder {str(made)!r} for the {role} is user id {found.st_uid}'s with "
                        f"mode {stat.S_IMODE(found.st_mode):04o} (made or changed since the tool "
                        "looked), and the tool runs as root: whoever can write it could swap the "
                        "copy for a link; remove it, or run the tool as that user; nothing changed"
                    )
        # each new folder's entry in its parent, so that the file moved into it later (whose
        # own folder is flushed after the rename) is not lost with the folder on a power cut
        for created in reversed(missing):
            fsync_path(created.parent)
    except OSError as exc:
        failed = exc.filename if exc.filename is not None else folder
        raise BackupError(
            f"cannot create folder {str(failed)!r} for the {role}: {cause(exc)}"
        ) from exc
    lock = target.with_name(f".{target.name}.lock")
    lock_fd = hold(lock, role, other_run)
    try:
        # a killed run's: a hot -journal would be rolled into the copy
        for stale in (partial, *(partial.with_name(partial.name + s) for s in SIDE_FILES)):
            try:
                stale.unlink(missing_ok=True)
            except OSError as exc:
                raise BackupError(
                    f"cannot remove {str(stale)!r}, left by an earlier run, from folder "
                    f"{str(folder)!r} for the {role}: {cause(exc)}; remove it"
                ) from exc
        try:
            fd = os.open(partial, os.O_RDWR | os.O_CREAT | os.O_EXCL | NOFOLLOW | CLOEXEC, 0o644)
        except FileExistsError as exc:  # put there since: someone else writes this folder
            raise BackupError(
                f"{str(partial)!r} was created by another process while this run held its lock; "
                "no other user should write this folder"
            ) from exc
        except OSError as exc:
            raise BackupError(
                f"cannot write to folder {str(folder)!r} for the {role}: {cause(exc)}"
            ) from exc
        # kept open until the run ends, for fchmod/fchown and the check before the rename; its
        # close drops no lock of SQLite's: the copy's connection is closed by then
        claim = Claim(fd, os.fstat(fd))
        try:
            yield claim
        finally:
            try:
                if not claim.keep and os.path.samestat(claim.created, os.lstat(partial)):
                    partial.unlink()
            except FileNotFoundError:  # renamed into place
                pass
            finally:
                os.close(fd)
    finally:
        release(lock, lock_fd)


def hold(lock: Path, role: str, other_run: str) -> int:
    """An open descriptor of the lock file ``lock`` (created if missing) holding its ``flock``.

    The lock is on a file of its own, which SQLite never opens: on NFS, Linux emulates ``flock``
    by a POSIX lock of the whole file, which conflicts with SQLite's own POSIX locks on the
    file it writes, so a ``flock`` on the temporary copy made the copy wait for itself forever.
    Not following a symbolic link, and never truncated or written: whatever a user who can
    write the folder puts at that name is not changed (a symbolic link there is refused, a hard
    link only locked). Read-write where it can (NFS's emulated exclusive ``flock`` needs a file
    open for writing, flock(2)), else read-only: the lock file of a killed run of another user
    (root's, which the service's user may read, not write)."""
    while True:
        fd, created = open_lock(lock, role)
        opened = os.fstat(fd)
        if not stat.S_ISREG(opened.st_mode):
            os.close(fd)
            raise BackupError(f"lock file {str(lock)!r} is not a regular file; remove it")
        if fcntl is None:
            return fd
        if created:  # only this run's own file: not one linked there
            # readable by the next run whoever it runs as (root now, the service's user later)
            os.fchmod(fd, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise BackupError(
                f"{other_run} is running (it holds {str(lock)!r}); wait for it to end"
            ) from None
        except OSError as exc:
            os.close(fd)
            raise BackupError(
                f"cannot lock {str(lock)!r} (user id {opened.st_uid}'s): {cause(exc)}; if no "
                "other backup or restore of that file runs, remove it"
            ) from exc
        try:
            if os.path.samestat(opened, os.lstat(lock)):
                return fd
        except FileNotFoundError:
            pass
        # the run that held it removed it meanwhile (``release``): this is no longer the lock
        os.close(fd)


def open_lock(lock: Path, role: str) -> tuple[int, bool]:
    """``lock`` opened for ``hold``, and whether this call created it: read-write, created if
    missing, else (an existing file this user may not write) read-only; BackupError naming the
    folder, the lock file or the link otherwise."""
    flags = NOFOLLOW | CLOEXEC | NONBLOCK  # NONBLOCK: a FIFO put there would wait forever
    existing = False
    try:
        try:
            return os.open(lock, os.O_RDWR | os.O_CREAT | os.O_EXCL | flags, 0o644), True
        except FileExistsError:
            existing = True
        try:
            return os.open(lock, os.O_RDWR | flags), False
        except PermissionError:
            return os.open(lock, os.O_RDONLY | flags), False
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise BackupError(
                f"lock file {str(lock)!r} is a symbolic link; remove it (no other user should "
                f"write folder {str(lock.parent)!r})"
            ) from exc
        if existing:
            raise BackupError(
                f"cannot open lock file {str(lock)!r}: {cause(exc)}; if no other backup or "
                "restore of that file runs, remove it"
            ) from exc
        raise BackupError(
            f"cannot write to folder {str(lock.parent)!r} for the {role}: {cause(exc)}"
        ) from exc


def release(lock: Path, fd: int) -> None:
    """Remove the lock file ``hold`` returned ``fd`` of, if it is still there, then unlock it:
    a run that opened it meanwhile finds it gone once it holds it, and opens the new one."""
    try:
        if os.path.samestat(os.fstat(fd), os.lstat(lock)):
            lock.unlink()
    except OSError:  # gone, or not this user's to remove (a sticky folder): left, harmless
        pass
    finally:
        os.close(fd)


def inspect(connection: sqlite3.Connection) -> tuple[str, dict[str, int]]:
    """``PRAGMA integrity_check`` verdict ('ok' when sound) and the row count of every table."""
    verdict = "; ".join(str(row[0]) for row in connection.execute("PRAGMA integrity_check"))
    names = [
        str(row[0])
        for row in connection.execute(
            "SELECT name FROM sqlite_schema WHERE type = 'table' AND name NOT LIKE 'sqlite_%' "
            "ORDER BY name"
        )
    ]
    counts = {
        name: int(connection.execute(f'SELECT count(*) FROM "{name}"').fetchone()[0])
        for name in names
    }
    return verdict, counts


def fsync_path(path: Path) -> None:
    """Flush a file, or a folder entry after a rename, to the disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def copy_database(source: sqlite3.Connection, target: Path) -> tuple[str, dict[str, int]]:
    """Copy ``source`` into the new file ``target`` in one snapshot, then check the copy."""
    with closing(sqlite3.connect(sqlite_uri(target, "rwc"), uri=True)) as copy:
        source.backup(copy)  # pages=-1: the whole snapshot in one read transaction
        copy.execute("PRAGMA journal_mode=DELETE")  # one self-contained file, no -wal
        verdict, tables = inspect(copy)
    fsync_path(target)
    return verdict, tables


def backup(database: Path, destination: Path, overwrite: bool = False) -> Report:
    """Write a consistent, checked copy of ``database`` to ``destination`` (service may run)."""
    destination = checked(destination, "backup file", "backup", keep_name=True)
    database = checked(database, "database", "backup", reads=True, database=True)
    if destination.is_dir():
        raise BackupError(f"backup file {str(destination)!r} is a folder; name a file in it")
    if destination.exists() and not overwrite:
        raise BackupError(f"backup file {str(destination)!r} exists; pass --overwrite to replace")
    if destination.resolve() == database.resolve():
        raise BackupError("backup file and database are the same file")
    partial = destination.with_name(f".{destination.name}.partial")
    with (
        closing(open_existing(database, "database")) as source,
        claimed(
            partial, destination, "backup file", f"another backup to {str(destination)!r}"
        ) as claim,
    ):
        try:
            verdict, tables = copy_database(source, partial)
        except sqlite3.DatabaseError as exc:
            if not unreadable(exc):
                raise
            raise BackupError(
                f"database {str(database)!r} is no database SQLite can read: {exc}"
            ) from exc
        if verdict != "ok":
            raise BackupError(f"the copy of {str(database)!r} failed integrity_check: {verdict}")
        claim.still_at(partial)
        os.replace(partial, destination)
        fsync_path(destination.parent)
    return Report(
        "backup", str(database), str(destination), verdict, tables, destination.stat().st_size
    )


UNREADABLE = (sqlite3.SQLITE_CORRUPT, sqlite3.SQLITE_NOTADB)
"""SQLite's codes for a file it cannot read as a database: damaged ("database disk image is
malformed") or not one at all ("file is not a database")."""


def unreadable(error: sqlite3.Error) -> bool:
    """Whether ``error`` says the file is no database SQLite can read (``UNREADABLE``); a busy
    or locked file (other codes) is not a damaged one. ``& 0xFF``: the primary code."""
    code = getattr(error, "sqlite_errorcode", None)
    return code is not None and code & 0xFF in UNREADABLE


NO_TABLES = "no tables (an empty file is an empty database to SQLite): no backup of the store"
"""``verify``'s verdict for a file without tables, which ``restore`` refuses."""


def verify(path: Path) -> Report:
    """Integrity verdict and table row counts of a database or backup file.

    A file SQLite cannot read is a verdict too, not a failure of the command: the report then
    holds SQLite's error as its ``integrity`` and no table counts (exit status 1). So is one that
    holds no tables (``NO_TABLES``: an empty file, which SQLite reads as an empty database):
    ``restore`` refuses it, and ``verify`` said ``ok``."""
    path = checked(path, "file", "verify", reads=True)
    with closing(open_existing(path, "file")) as connection:
        try:
            verdict, tables = inspect(connection)
        except sqlite3.DatabaseError as exc:
            if not unreadable(exc):
                raise
            verdict, tables = str(exc), {}
    if verdict == "ok" and not tables:
        verdict = NO_TABLES
    return Report("verify", str(path), str(path), verdict, tables, path.stat().st_size)


def swap_in(copy: Path, database: Path, stamp: str) -> tuple[str, ...]:
    """Rename the database and its side files to ``<name>.pre-restore-<stamp>[-wal|-shm]``,
    then ``copy`` to ``database``; the names moved aside.

    If a rename fails, the files moved so far are put back (BackupError: nothing changed). If
    that fails too, HalfRestoredError says where the old files and ``copy`` are: until one of
    them is moved back, ``database`` holds no database (or one without its ``-wal``), and the
    service started with auto-migrate would create an empty one there."""
    moved: list[tuple[Path, Path]] = []
    try:
        for suffix in ("", *SIDE_FILES):
            current = database.with_name(database.name + suffix)
            if current.exists():
                aside = database.with_name(f"{database.name}.pre-restore-{stamp}{suffix}")
                os.replace(current, aside)
                moved.append((current, aside))
        os.replace(copy, database)
    except OSError as exc:
        # the database first: its -wal must never come back without it (nor next to the copy)
        for done, (current, aside) in enumerate(moved):
            try:
                os.replace(aside, current)
            except OSError as back:
                stuck = ", ".join(repr(str(name)) for _, name in moved[done:])
                raise HalfRestoredError(
                    f"could not put the restored copy in place of {str(database)!r}: {exc}; "
                    f"moving the old files back failed too: {back}. {str(database)!r} is not "
                    f"a usable database now: the old files still moved aside are {stuck}, the "
                    f"checked restored copy is {str(copy)!r}. Before starting the service (it "
                    f"would create an empty database there), rename those files back (drop "
                    f"'.pre-restore-{stamp}' from their names), or, with no -wal left next to "
                    f"it, the restored copy to {str(database)!r}"
                ) from exc
        raise BackupError(
            f"could not put the restored copy in place of {str(database)!r}: {exc}; the "
            "database was left as it was (nothing restored)"
        ) from exc
    return tuple(str(aside) for _, aside in moved)


def free_stamp(database: Path, stamp: str) -> str:
    """``stamp``, or ``stamp.1``, ``stamp.2``…: the first for which no
    ``<name>.pre-restore-<stamp>[-wal|-shm|-journal]`` exists yet.

    Two restores in the same second moved the second's database onto the first's
    ``.pre-restore-<time>`` name, and ``os.replace`` deleted the database moved aside first."""
    candidate, n = stamp, 0
    while any(
        database.with_name(f"{database.name}.pre-restore-{candidate}{suffix}").exists()
        for suffix in ("", *SIDE_FILES)
    ):
        n += 1
        candidate = f"{stamp}.{n}"
    return candidate


def in_use(database: Path) -> bool:
    """Whether another process has the WAL database open (holds the ``-shm`` file's DMS lock).

    A service running on the file would go on writing to the moved-aside copy and answer
    ``/learn`` with 200 for experiences that the restored file never sees."""
    return held(database.with_name(database.name + "-shm"), database)


def held(shm: Path, database: Path) -> bool:
    """Whether another process holds the DMS lock of ``shm``, the ``-shm`` file of ``database``
    (or of the files moved aside from it); False when there is no such file."""
    if fcntl is None or not shm.exists():
        return False
    try:
        # read-write: only a write lock can find the readers' shared one
        fd = os.open(shm, os.O_RDWR | NOFOLLOW | CLOEXEC)
    except OSError as exc:
        raise BackupError(
            f"cannot tell whether {str(database)!r} is open in another process (the service?): "
            f"cannot open its {str(shm)!r} to ask: {cause(exc)}; run the tool as the user the "
            "service runs as"
        ) from exc
    try:
        fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB, 1, WAL_DMS_BYTE)
    except OSError as exc:
        if exc.errno in (errno.EAGAIN, errno.EACCES):
            return True
        raise
    else:
        fcntl.lockf(fd, fcntl.LOCK_UN, 1, WAL_DMS_BYTE)
        return False
    finally:
        os.close(fd)


def take_over_ownership(claim: Claim, database: Path) -> None:
    """Give the restored copy (``claim``'s file, changed through its descriptor, not its path)
    the permission bits of the ``database`` it replaces and, run as root, its owner: a restore
    run with ``sudo`` left a root-owned ``0644`` file that the service's user could not write,
    so the service's start was refused. Root runs only in folders of root's
    (``checked``), so a new database stays root's, as that folder's files are.
    BackupError where the file would end up another user's than the service's: root that may
    not change owners, or a restore by another user than the database's owner that leaves it
    no access through the file's group or other bits."""
    try:
        old = database.stat()
    except FileNotFoundError:
        return
    mode = stat.S_IMODE(old.st_mode)
    if not hasattr(os, "geteuid"):  # not POSIX (no fchmod before Python 3.13): no owners
        return
    os.fchmod(claim.fd, mode)
    euid = os.geteuid()
    if euid == 0:
        try:
            os.fchown(claim.fd, old.st_uid, old.st_gid)
        except PermissionError as exc:
            raise BackupError(
                f"cannot give the restored copy of {str(database)!r} the owner of the database "
                f"it replaces (user id {old.st_uid}, group id {old.st_gid}): {exc.strerror}; "
                "the tool runs as root without the right to change owners (a user namespace, "
                "an NFS root_squash, a dropped CAP_CHOWN); run it as that user; not restored"
            ) from exc
        return
    if old.st_uid == euid:
        return
    try:  # the owner may give its file any group it is a member of
        os.fchown(claim.fd, -1, old.st_gid)
        same_group = True
    except PermissionError:
        same_group = False
    if mode & 0o006 == 0o006 or (same_group and mode & 0o060 == 0o060):
        print(
            f"warning: the restored {str(database)!r} belongs to user id {euid} (this user), "
            f"not {old.st_uid} as before; mode {mode:04o} lets that user read and write it",
            file=sys.stderr,
        )
        return
    raise BackupError(
        f"database {str(database)!r} belongs to user id {old.st_uid} (the service's?) with mode "
        f"{mode:04o}; restored by this user (id {euid}) it would belong to {euid}, and user id "
        f"{old.st_uid} could no longer read and write it; run the tool as user id {old.st_uid}; "
        "not restored"
    )


def refuse_in_use(database: Path) -> None:
    """BackupError if another process has ``database`` open (``in_use``)."""
    if in_use(database):
        raise BackupError(
            f"{str(database)!r} is open in another process (the service?); stop it, then restore"
        )


def refuse_opened_during_swap(database: Path, moved: Sequence[str]) -> None:
    """BackupError if another process holds the ``-shm`` moved aside or a new one next to the
    restored ``database``, said after the swap, so the message says what is in place.

    Any process with the database open holds its ``-shm``: a service started between the last
    ``refuse_in_use`` and the swap, which goes on writing to the files moved aside (and
    answering ``/learn`` with 200), but also a cron ``backup`` or a ``verify`` (both open it
    read-write). Holding only the files moved aside, that process cannot reach the restored
    copy, which is in place and intact: stopping it is enough. One holding the new ``-shm`` has
    the restored file itself open (a service that found no database during the swap may have
    created one, and its ``-wal`` is next to the copy now): restore again once it is stopped."""
    aside = [Path(name) for name in moved if name.endswith("-shm")]
    new = database.with_name(database.name + "-shm")
    busy: list[str] = []
    on_new = False
    for shm in (*aside, new):
        try:
            if held(shm, database):
                busy.append(repr(str(shm)))
                on_new = on_new or shm == new
        except BackupError:  # one this user cannot open was made by another since the check
            busy.append(f"{str(shm)!r} (perhaps: this user cannot open it to ask)")
            on_new = on_new or shm == new
    if not busy:
        return
    opened = (
        "another process (the service, a backup or a verify?) opened the database during the "
        f"restore (it holds {', '.join(busy)}); "
    )
    aside_files = f"the files moved aside are {', '.join(map(repr, moved))}"
    if on_new:
        raise BackupError(
            opened + f"the restored copy, intact when it was put in place at {str(database)!r}, "
            f"is open in that process, which may have written next to it; {aside_files}; stop "
            "that process and restore again"
        )
    raise BackupError(
        opened + f"the restored copy is in place at {str(database)!r} and intact, and only the "
        f"files moved aside are held ({aside_files}): stopping that process is enough (what it "
        "wrote since went to the files moved aside)"
    )


def restore(backup_file: Path, database: Path) -> Report:
    """Replace ``database`` by a checked copy of ``backup_file``; the service must be stopped
    (refused while another process has the database open)."""
    database = checked(database, "database", "restore", database=True)
    backup_file = checked(backup_file, "backup file", "restore", reads=True)
    if backup_file.resolve() == database.resolve():
        raise BackupError("backup file and database are the same file")
    if database.is_dir():
        # move_aside would rename the folder and put the database in its place
        raise BackupError(f"database {str(database)!r} is a folder, not a SQLite file")
    refuse_in_use(database)
    partial = database.with_name(f".{database.name}.restoring")
    with (
        closing(open_existing(backup_file, "backup file")) as source,
        claimed(partial, database, "database", f"another restore of {str(database)!r}") as claim,
    ):
        try:
            verdict, tables = inspect(source)
        except sqlite3.DatabaseError as exc:
            if not unreadable(exc):
                raise
            raise BackupError(
                f"backup file {str(backup_file)!r} is no database SQLite can read: {exc}; "
                "not restored"
            ) from exc
        if verdict != "ok":
            raise BackupError(
                f"backup {str(backup_file)!r} failed integrity_check: {verdict}; not restored"
            )
        if not tables:
            # SQLite reads an empty file as an empty database: a failed copy or a wrong
            # name would replace the database by none, the service then migrating it anew
            raise BackupError(
                f"backup file {str(backup_file)!r} holds no tables (an empty file is an empty "
                "database to SQLite), so it is no backup of the service's; not restored"
            )
        verdict, tables = copy_database(source, partial)
        if verdict != "ok":
            raise BackupError(f"the restored copy failed integrity_check: {verdict}")
        take_over_ownership(claim, database)
        # again: checking and copying a large backup takes minutes, time to start the service
        refuse_in_use(database)
        claim.still_at(partial)
        try:
            stamp = free_stamp(database, time.strftime("%Y%m%dT%H%M%S"))
            moved = swap_in(partial, database, stamp)
        except HalfRestoredError:
            claim.keep = True  # the one copy of the restore while the old database is not back
            raise
        fsync_path(database.parent)
        refuse_opened_during_swap(database, moved)
    return Report(
        "restore", str(database), str(backup_file), verdict, tables, database.stat().st_size, moved
    )


def no_nul(path: Path, what: str) -> Path:
    """``path``, or BackupError for one holding a NUL byte (a ``%00`` in a URL), which no file
    name can: it ended in ``ValueError: embedded null byte``, a traceback."""
    if "\x00" in str(path):
        raise BackupError(f"the {what} path {str(path)!r} holds a NUL byte, which no file name can")
    return path


def main(argv: Sequence[str] | None = None, environ: Mapping[str, str] = os.environ) -> int:
    parser = argparse.ArgumentParser(prog="sqlite_backup.py", description="SQLite backup/restore")
    parser.add_argument("--database", help="path or sqlite:/// URL (default $FDT_DATABASE_URL)")
    commands = parser.add_subparsers(dest="command", required=True)
    make = commands.add_parser("backup", help="copy the live database to FILE")
    make.add_argument("file", type=Path)
    make.add_argument("--overwrite", action="store_true", help="replace an existing FILE")
    back = commands.add_parser("restore", help="replace the (stopped) database by FILE")
    back.add_argument("file", type=Path)
    check = commands.add_parser("verify", help="integrity check and row counts of FILE")
    check.add_argument("file", type=Path)
    args = parser.parse_args(argv)
    try:
        if args.command == "verify":
            report = verify(no_nul(args.file, "file"))
        else:
            database = no_nul(database_from(environ, args.database), "database")
            no_nul(args.file, "file")
            if args.command == "backup":
                report = backup(database, args.file, overwrite=args.overwrite)
            else:
                report = restore(args.file, database)
    except (BackupError, sqlite3.Error, OSError) as error:
        # OSError: a folder this user cannot create or write (the image's user 10001 and
        # /backups), a path through a file; one line as for every other refusal, no traceback
        print(f"{args.command} failed: {error}", file=sys.stderr)
        return 1
    print(json.dumps(asdict(report), indent=2, sort_keys=True))
    return 0 if report.integrity == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
