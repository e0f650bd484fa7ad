"""Session logs on disk: durable JSON lines, atomic saves and the download bundle."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import re
import tempfile
import threading
import time
import warnings
import zipfile
from pathlib import Path
from typing import Any, NamedTuple


class LogError(ValueError):
    """A log file that cannot be read back (damaged before its last line, not just torn)."""


class BundleError(ValueError):
    """An uploaded bundle refused; the message says what was wrong and why."""


class TornTailWarning(UserWarning):
    """A torn last line was dropped: the writer was interrupted mid-line."""


_MAX_LINE_BYTES = 1_000_000  # the default longest line; a step record is a few hundred bytes


class _Undecodable(ValueError):
    """A line that is not valid strict JSON (internal: turned into a torn tail or LogError)."""


# ---------------------------------------------------------------------------------------------
# Reading JSON lines


def _refuse_constant(name: str) -> Any:
    # json.loads would otherwise turn NaN / Infinity into floats the browser's JSON cannot parse
    raise _Undecodable(f"non-finite constant {name} (the log is written with allow_nan=False)")


# one shared decoder: json.loads(..., parse_constant=...) would build a new one for every line
_DECODER = json.JSONDecoder(parse_constant=_refuse_constant)


def _decode_line(raw: bytes) -> Any:
    """The JSON value of one line; ``_Undecodable`` with the reason if it is not strict JSON."""
    try:
        return _DECODER.decode(raw.decode("utf-8"))
    except _Undecodable:
        raise
    except RecursionError as error:  # a hostile "[[[[..." line; not a ValueError
        raise _Undecodable("nested too deeply") from error
    except ValueError as error:  # JSONDecodeError, UnicodeDecodeError, int too long
        raise _Undecodable(str(error)) from error


def _bad_line(source: str, number: int, raw: bytes, reason: str) -> LogError:
    snippet = raw[:60].decode("utf-8", errors="replace")
    return LogError(
        f"{source} line {number} is not a log record ({reason}): {snippet!r}; the log is "
        "damaged before its last line, so restore it from a bundle or delete that line"
    )


def _record_of(source: str, number: int, raw: bytes, max_line_bytes: int) -> dict:
    """The record on a complete line, or ``LogError`` naming the line."""
    if len(raw) > max_line_bytes:
        reason = f"{len(raw)} bytes, more than max_line_bytes={max_line_bytes}"
        raise _bad_line(source, number, raw, reason)
    try:
        value = _decode_line(raw)
    except _Undecodable as error:
        raise _bad_line(source, number, raw, str(error)) from error
    if not isinstance(value, dict):
        raise _bad_line(source, number, raw, f"a JSON {type(value).__name__}, not an object")
    return value


def _is_torn(raw: bytes, max_line_bytes: int) -> bool:
    """Whether a newline-terminated last line is torn: short enough to try, yet not JSON."""
    if len(raw) > max_line_bytes:
        return False  # complete but oversized: a bad line, reported by _record_of
    try:
        _decode_line(raw)
    except _Undecodable:
        return True
    return False


class _Parsed(NamedTuple):
    records: list[dict]
    torn_offset: int | None  # byte offset where the dropped torn line starts


def _parse(data: bytes, source: str, max_line_bytes: int) -> _Parsed:
    """Records of a JSON-lines byte string and where its torn tail starts, if it has one."""
    lines = data.split(b"\n")
    tail = lines.pop()  # the bytes after the last newline: empty unless the last line is torn
    torn_offset = len(data) - len(tail) if tail else None
    if torn_offset is None and lines and _is_torn(lines[-1], max_line_bytes):
        torn_offset = len(data) - len(lines.pop()) - 1
    records = [
        _record_of(source, number, raw, max_line_bytes) for number, raw in enumerate(lines, 1)
    ]
    return _Parsed(records, torn_offset)


class LogContents(NamedTuple):
    """The records of a log and whether a torn last line was dropped."""

    records: list[dict]
    torn_tail: bool  # True if a torn last line was dropped


def parse_log_bytes(data: bytes, source: str, max_line_bytes: int = 1_000_000) -> LogContents:
    """Records of JSON-lines bytes; a torn last line is dropped with a ``TornTailWarning``.

    ``source`` names the bytes in messages. A bad line before the last one (not JSON, not an
    object, NaN or Infinity, longer than ``max_line_bytes``) raises ``LogError``.
    """
    records, torn_offset = _parse(data, source, max_line_bytes)
    if torn_offset is not None:
        warnings.warn(
            f"{source}: dropped a torn last line at byte offset {torn_offset} "
            f"({len(data) - torn_offset} bytes); the writer was interrupted mid-line",
            TornTailWarning,
            stacklevel=2,
        )
    return LogContents(records, torn_offset is not None)


def read_log(path: Path, max_line_bytes: int = 1_000_000) -> LogContents:
    """Records of the log at ``path``, by the rules of ``parse_log_bytes``."""
    return parse_log_bytes(Path(path).read_bytes(), str(path), max_line_bytes)


# ---------------------------------------------------------------------------------------------
# Writing


def _fsync_directory(directory: Path) -> None:
    # a new or renamed file survives a power cut only once its directory entry is on disk too
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _rfind_newline(file: io.BufferedRandom, end: int, chunk: int = 1 << 16) -> int:
    """Offset of the last b"\\n" before ``end`` in ``file``, or -1; reads backwards in chunks."""
    while end > 0:
        start = max(0, end - chunk)
        file.seek(start)
        found = file.read(end - start).rfind(b"\n")
        if found >= 0:
            return start + found
        end = start
    return -1


def _intact_length(file: io.BufferedRandom, size: int) -> int:
    """Bytes of ``file`` before a torn last line, by the rules ``read_log`` drops it under."""
    if size == 0:
        return 0
    last_newline = _rfind_newline(file, size)
    if last_newline + 1 < size:  # bytes after the last newline: a line cut mid-write
        return last_newline + 1
    line_start = _rfind_newline(file, last_newline) + 1
    file.seek(line_start)
    if _is_torn(file.read(last_newline - line_start), _MAX_LINE_BYTES):
        return line_start
    return size


def _repair_tail(path: Path) -> None:
    """Cut a torn last line off the log at ``path`` so new lines never glue onto it."""
    with open(path, "r+b") as file:
        size = file.seek(0, os.SEEK_END)
        intact = _intact_length(file, size)
        if intact == size:
            return
        file.truncate(intact)
        file.flush()
        os.fsync(file.fileno())
    warnings.warn(
        f"{path}: cut a torn last line at byte offset {intact} ({size - intact} bytes) "
        "before appending; the previous writer was interrupted mid-line",
        TornTailWarning,
        stacklevel=3,
    )


class SessionLog:
    """Append-only JSON-lines log of one session.

    Every ``append`` reaches the operating system at once (a killed process loses nothing);
    ``os.fsync`` (which a power cut needs) runs at most every ``sync_every`` seconds and at
    every ``sync``. ``lines_written`` counts the lines appended through this object.
    """

    def __init__(self, path: Path, sync_every: float = 1.0) -> None:
        if not (math.isfinite(sync_every) and sync_every >= 0):
            raise ValueError(f"sync_every must be a finite number >= 0 s, got {sync_every!r}")
        self.path = Path(path)
        self.sync_every = sync_every
        self.lines_written = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        existed = self.path.exists()
        if existed:
            _repair_tail(self.path)
        # unbuffered: each line is one os.write, so a failed write can be rolled back exactly
        self._file: io.FileIO | None = open(self.path, "ab", buffering=0)
        self._lock = threading.Lock()  # whole lines only, even with several writer threads
        if not existed:
            _fsync_directory(self.path.parent)
        self._last_sync = time.monotonic()
        self._synced_lines = 0

    def _open_file(self) -> io.FileIO:
        if self._file is None:
            raise ValueError(f"the session log {self.path} is closed; open a new SessionLog")
        return self._file

    def append(self, record: dict) -> None:
        """Write ``record`` as one JSON line; NaN or Infinity raise ``ValueError``."""
        if not isinstance(record, dict):
            raise TypeError(f"a log record must be a dict, got {type(record).__name__}")
        line = json.dumps(record, allow_nan=False, separators=(",", ":")).encode() + b"\n"
        with self._lock:
            file = self._open_file()
            _write_whole(file, line)
            self.lines_written += 1
            if time.monotonic() - self._last_sync >= self.sync_every:
                self._sync_locked(file)

    def _sync_locked(self, file: io.FileIO) -> None:
        os.fsync(file.fileno())
        self._last_sync = time.monotonic()
        self._synced_lines = self.lines_written

    def sync_if_due(self) -> bool:
        """fsync when lines wait unsynced and sync_every has passed (the server calls this
        every second, so a pause in writing does not leave the last lines unsynced)."""
        with self._lock:
            if self._file is None or self._synced_lines == self.lines_written:
                return False
            if time.monotonic() - self._last_sync < self.sync_every:
                return False
            self._sync_locked(self._file)
            return True

    def sync(self) -> None:
        """Flush and fsync now (at every episode end)."""
        with self._lock:
            self._sync_locked(self._open_file())

    def close(self) -> None:
        """Sync and close; closing twice is harmless."""
        with self._lock:
            if self._file is None:
                return
            try:
                self._sync_locked(self._file)
            finally:
                self._file.close()
                self._file = None

    def __enter__(self) -> SessionLog:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def _write_whole(file: io.FileIO, data: bytes) -> None:
    """Append all of ``data``; on an error cut the file back so no half line is left behind."""
    start = os.fstat(file.fileno()).st_size
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(file.fileno(), view) :]
    except BaseException:
        with contextlib.suppress(OSError):
            os.ftruncate(file.fileno(), start)
        raise


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Replace ``path`` with ``data`` so that a crash leaves either the old file or the new."""
    path = Path(path)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"cannot save {path}: create the folder {path.parent} first")
    temp = tempfile.NamedTemporaryFile(  # closed before the rename
        dir=path.parent, prefix=f".{path.name}.", suffix=".tmp", delete=False
    )
    try:
        with temp:
            temp.write(data)
            temp.flush()
            os.fsync(temp.fileno())
        os.replace(temp.name, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temp.name)
        raise
    _fsync_directory(path.parent)


# ---------------------------------------------------------------------------------------------
# Bundles

BUNDLE_MEMBERS = ("log.jsonl", "manifest.json", "evaluations.csv", "learner.npz")
_REQUIRED_MEMBERS = ("log.jsonl", "manifest.json")
_RATIO_FREE_BYTES = 1_000_000  # small members may compress well (a log of zeros) harmlessly
_CHUNK_BYTES = 1 << 20
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")


class BundleLimits(NamedTuple):
    """What an uploaded bundle may hold; sizes are uncompressed bytes."""

    max_member_bytes: int = 200_000_000  # per member
    max_total_bytes: int = 400_000_000  # all members
    max_ratio: float = 200.0  # uncompressed / compressed per member of 1 MB or more (zip bombs)
    max_line_bytes: int = 1_000_000


_DEFAULT_LIMITS = BundleLimits()  # NamedTuples are immutable: one shared default is safe


class Bundle(NamedTuple):
    """A session read back from its bundle."""

    manifest: dict
    records: list[dict]
    evaluations: list[dict]  # numeric cells as float, empty cells as None, others as str
    learner_npz: bytes | None  # None if the bundle has no learner.npz


def _log_bytes_without_torn_tail(log_path: Path) -> bytes:
    data = Path(log_path).read_bytes()
    torn_offset = _parse(data, str(log_path), _MAX_LINE_BYTES).torn_offset  # LogError if damaged
    return data if torn_offset is None else data[:torn_offset]


def _csv_cell(value: object, row: int, column: str) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(
            f"evaluations row {row} column {column!r} is {value}; use None for a missing value"
        )
    return value


def _evaluations_csv(evaluations: list[dict]) -> bytes:
    """The evaluations as CSV; the columns are every key, in the order first seen."""
    if not evaluations:
        return b""
    columns = list(dict.fromkeys(key for row in evaluations for key in row))
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=columns, restval="")
    writer.writeheader()
    for number, row in enumerate(evaluations, 1):
        writer.writerow({key: _csv_cell(value, number, key) for key, value in row.items()})
    return text.getvalue().encode("utf-8")


def write_bundle(
    log_path: Path, manifest: dict, evaluations: list[dict], learner_npz: bytes
) -> bytes:
    """The zip a session downloads as: its log, manifest, evaluations and learner.

    A torn last line of the log is left out, so the bundle always reads back.
    """
    members = {
        "log.jsonl": _log_bytes_without_torn_tail(log_path),
        "manifest.json": (json.dumps(manifest, indent=2, allow_nan=False) + "\n").encode(),
        "evaluations.csv": _evaluations_csv(evaluations),
        "learner.npz": bytes(learner_npz),
    }
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name in BUNDLE_MEMBERS:
            archive.writestr(name, members[name])
    return buffer.getvalue()


def _open_archive(data: bytes) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, OSError, EOFError) as error:
        raise BundleError(
            f"not a zip archive ({error}); upload the .zip a session saved"
        ) from error


def _name_problem(info: zipfile.ZipInfo) -> str | None:
    """Why a member's name is refused, or None if it is one of BUNDLE_MEMBERS."""
    name = info.filename
    if name != info.orig_filename:
        return "has a NUL byte"
    if name.startswith("/"):
        return "is an absolute path"
    if ".." in name:
        return 'contains ".."'
    if "\\" in name:
        return "contains a backslash"
    if re.match(r"[A-Za-z]:", name):
        return "starts with a drive letter"
    if info.is_dir():
        return "is a directory"
    if name not in BUNDLE_MEMBERS:
        return f"is not a bundle member (expected only {', '.join(BUNDLE_MEMBERS)})"
    return None


def _check_member(info: zipfile.ZipInfo, limits: BundleLimits) -> None:
    """Refuse a member by its header alone: its name, encryption, method and sizes."""
    problem = _name_problem(info)
    if problem is not None:
        raise BundleError(f"bundle member {info.filename!r} {problem}")
    if info.flag_bits & 0x1:
        raise BundleError(f"bundle member {info.filename!r} is encrypted; bundles never are")
    if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
        raise BundleError(
            f"bundle member {info.filename!r} uses compression method {info.compress_type}; "
            "only stored and deflated members are read"
        )
    if info.file_size > limits.max_member_bytes:
        raise BundleError(
            f"bundle member {info.filename!r} is {info.file_size} bytes uncompressed, more "
            f"than max_member_bytes={limits.max_member_bytes}"
        )
    ratio = info.file_size / max(info.compress_size, 1)
    if info.file_size >= _RATIO_FREE_BYTES and ratio > limits.max_ratio:
        raise BundleError(
            f"bundle member {info.filename!r} expands {ratio:.0f}-fold, more than "
            f"max_ratio={limits.max_ratio:g}: refused as a zip bomb"
        )


def _check_members(members: list[zipfile.ZipInfo], limits: BundleLimits) -> None:
    """Refuse the archive by its directory: bad, duplicate or missing members, total size."""
    seen: set[str] = set()
    for info in members:
        _check_member(info, limits)
        if info.filename in seen:
            raise BundleError(f"bundle member {info.filename!r} is duplicated")
        seen.add(info.filename)
    for name in _REQUIRED_MEMBERS:
        if name not in seen:
            raise BundleError(f"the bundle has no {name}; it is not a saved session")
    total = sum(info.file_size for info in members)
    if total > limits.max_total_bytes:
        raise BundleError(
            f"the bundle is {total} bytes uncompressed, more than "
            f"max_total_bytes={limits.max_total_bytes}"
        )


def _read_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, budget: int) -> bytes:
    """A member's bytes, read in chunks; refused once they pass its declared size or budget."""
    limit = min(info.file_size, budget)
    chunks: list[bytes] = []
    read = 0
    try:
        with archive.open(info) as member:
            while chunk := member.read(_CHUNK_BYTES):
                read += len(chunk)
                if read > limit:  # the header lied about the size, or the total ran out
                    raise BundleError(
                        f"bundle member {info.filename!r} holds more than its declared "
                        f"{info.file_size} bytes or the size limits allow"
                    )
                chunks.append(chunk)
    # zipfile signals an unsupported compression method with NotImplementedError and an
    # encrypted member with RuntimeError. The header checks refuse both first; these are
    # the backstop for archives we refuse, not missing code.
    except (zipfile.BadZipFile, OSError, EOFError, NotImplementedError, RuntimeError) as error:
        raise BundleError(f"bundle member {info.filename!r} is corrupt: {error}") from error
    return b"".join(chunks)


def _read_members(archive: zipfile.ZipFile, limits: BundleLimits) -> dict[str, bytes]:
    members = archive.infolist()
    _check_members(members, limits)
    contents: dict[str, bytes] = {}
    budget = limits.max_total_bytes
    for info in members:
        contents[info.filename] = _read_member(archive, info, min(budget, limits.max_member_bytes))
        budget -= len(contents[info.filename])
    return contents


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _parse_manifest(data: bytes) -> dict:
    """The manifest, refused unless it is a jaql-session manifest of format version 1."""
    try:
        manifest = _decode_line(data)
    except _Undecodable as error:
        raise BundleError(f"manifest.json is not strict JSON: {error}") from error
    if not isinstance(manifest, dict):
        raise BundleError(f"manifest.json holds a JSON {type(manifest).__name__}, not an object")
    if manifest.get("format") != "jaql-session":
        raise BundleError(
            f'manifest.json "format" is {manifest.get("format")!r}, not "jaql-session"'
        )
    version = manifest.get("format_version")
    if not (_is_int(version) and version == 1):
        raise BundleError(f'manifest.json "format_version" is {version!r}; only 1 can be read')
    _check_manifest_fields(manifest)
    return manifest


def _check_manifest_fields(manifest: dict) -> None:
    missing = [key for key in ("world", "learner", "parameters", "counts") if key not in manifest]
    if missing:
        raise BundleError(f"manifest.json lacks {', '.join(missing)}")
    if not isinstance(manifest["parameters"], dict):
        raise BundleError('manifest.json "parameters" must be an object')
    counts = manifest["counts"]
    if not isinstance(counts, dict):
        raise BundleError('manifest.json "counts" must be an object')
    for key in ("records", "steps"):
        if not (_is_int(counts.get(key)) and counts[key] >= 0):
            raise BundleError(
                f'manifest.json counts["{key}"] is {counts.get(key)!r}; it must be a count >= 0'
            )


def _parse_bundle_log(data: bytes, limits: BundleLimits) -> list[dict]:
    """The records of log.jsonl; a bad line, a torn tail or a record without a kind refuse."""
    try:
        records, torn_offset = _parse(data, "log.jsonl", limits.max_line_bytes)
    except LogError as error:
        raise BundleError(str(error)) from error
    if torn_offset is not None:
        raise BundleError(
            f"log.jsonl ends in a torn line at byte offset {torn_offset}; a saved bundle "
            "never does, so the file was altered or cut short"
        )
    for number, record in enumerate(records, 1):
        if not isinstance(record.get("kind"), str):
            raise BundleError(f'log.jsonl line {number} has no string "kind"')
    return records


def _check_counts(manifest: dict, records: list[dict]) -> None:
    counts = manifest["counts"]
    steps = sum(1 for record in records if record["kind"] == "step")
    if counts["records"] != len(records) or counts["steps"] != steps:
        raise BundleError(
            f"manifest.json counts records={counts['records']}, steps={counts['steps']} but "
            f"log.jsonl has {len(records)} records, {steps} steps; the files do not belong "
            "together"
        )


def _csv_value(cell: str | None) -> float | str | None:
    if cell is None or cell == "":
        return None
    return float(cell) if _NUMBER.fullmatch(cell) else cell


def _parse_evaluations(data: bytes) -> list[dict]:
    """The rows of evaluations.csv: numbers as float, empty cells as None."""
    try:
        rows = list(csv.DictReader(io.StringIO(data.decode("utf-8"), newline="")))
    except (UnicodeDecodeError, csv.Error) as error:
        raise BundleError(f"evaluations.csv cannot be read: {error}") from error
    for number, row in enumerate(rows, 2):
        if None in row:  # DictReader files cells beyond the header under the key None
            raise BundleError(f"evaluations.csv line {number} has more cells than the header")
    return [{key: _csv_value(cell) for key, cell in row.items()} for row in rows]


def read_bundle(data: bytes, limits: BundleLimits = _DEFAULT_LIMITS) -> Bundle:
    """The session in an uploaded bundle, read in memory; ``BundleError`` says why if refused."""
    with _open_archive(data) as archive:
        contents = _read_members(archive, limits)
    manifest = _parse_manifest(contents["manifest.json"])
    records = _parse_bundle_log(contents["log.jsonl"], limits)
    _check_counts(manifest, records)
    evaluations = _parse_evaluations(contents.get("evaluations.csv", b""))
    return Bundle(manifest, records, evaluations, contents.get("learner.npz"))
