"""Session logs on disk: round trips, torn tails, SIGKILL durability and hostile bundles."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

import server.logs as logs
from server.logs import (
    BUNDLE_MEMBERS,
    BundleError,
    BundleLimits,
    LogError,
    SessionLog,
    TornTailWarning,
    atomic_write_bytes,
    parse_log_bytes,
    read_bundle,
    read_log,
    write_bundle,
)

ROOT = Path(__file__).parents[2]


def step_record(index: int) -> dict:
    """A deterministic step record: the oracle for what line ``index`` of a log holds."""
    return {
        "kind": "step",
        "episode": index // 100,
        "t": index % 100,
        "phase": index % 2 + 1,
        "actor": "human" if index % 3 else "learner",
        "observation": [index * 0.1, -index / 3],
        "action": [(index % 7) / 7 - 0.5],
        "reward": -1.0 if index % 5 else 0.0,
        "next_observation": [(index + 1) * 0.1, -(index + 1) / 3],
        "terminated": index % 100 == 99,
        "truncated": False,
        "q": index / 1000,
        "confident": index % 4 != 0,
    }


def line_of(record: dict) -> bytes:
    return json.dumps(record, separators=(",", ":")).encode() + b"\n"


def write_lines(path: Path, records: list[dict], tail: bytes = b"") -> None:
    path.write_bytes(b"".join(line_of(record) for record in records) + tail)


def read_quietly(path: Path) -> logs.LogContents:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TornTailWarning)
        return read_log(path)


# ---------------------------------------------------------------------------------------------
# SessionLog and read_log


def test_appended_records_read_back_equal_one_compact_line_each(tmp_path):
    path = tmp_path / "session" / "log.jsonl"  # the folder does not exist yet
    records = [step_record(i) for i in range(25)] + [{"kind": "episode_end", "episode": 0}]
    with SessionLog(path) as log:
        for record in records:
            log.append(record)
        assert log.lines_written == 26
        assert log.path == path
    assert read_log(path) == (records, False)
    assert path.read_bytes() == b"".join(line_of(record) for record in records)


def test_a_reopened_log_continues_after_the_old_lines(tmp_path):
    path = tmp_path / "log.jsonl"
    with SessionLog(path) as log:
        for i in range(3):
            log.append(step_record(i))
    with SessionLog(path) as log:
        log.append(step_record(3))
        assert log.lines_written == 1  # lines appended through this object
    assert read_log(path).records == [step_record(i) for i in range(4)]


def test_a_torn_tail_is_dropped_with_a_warning_and_cut_before_new_appends(tmp_path):
    path = tmp_path / "log.jsonl"
    whole = b"".join(line_of(step_record(i)) for i in range(5))
    half = line_of(step_record(5))[:40]
    path.write_bytes(whole + half)
    with pytest.warns(TornTailWarning, match=rf"log\.jsonl.*byte offset {len(whole)}\b"):
        contents = read_log(path)
    assert contents == ([step_record(i) for i in range(5)], True)

    with pytest.warns(TornTailWarning, match=rf"byte offset {len(whole)}\b"):
        log = SessionLog(path)
    assert path.read_bytes() == whole
    log.append(step_record(6))
    log.close()
    with warnings.catch_warnings():
        warnings.simplefilter("error", TornTailWarning)  # no torn tail is left
        contents = read_log(path)
    assert contents == ([step_record(i) for i in range(5)] + [step_record(6)], False)


def test_an_unparseable_last_line_with_its_newline_is_also_torn(tmp_path):
    path = tmp_path / "log.jsonl"
    write_lines(path, [step_record(0)], tail=b'{"kind":"st\x00\x00\n')
    with pytest.warns(TornTailWarning):
        assert read_log(path) == ([step_record(0)], True)
    with pytest.warns(TornTailWarning):
        SessionLog(path).close()
    assert path.read_bytes() == line_of(step_record(0))


def test_reopening_an_intact_log_changes_nothing_and_does_not_warn(tmp_path):
    path = tmp_path / "log.jsonl"
    write_lines(path, [step_record(i) for i in range(3)])
    before = path.read_bytes()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        SessionLog(path).close()
    assert path.read_bytes() == before


@pytest.mark.parametrize(
    ("bad_line", "match"),
    [
        (b'{"kind": "step", "reward": ', "line 3 .*Expecting value"),
        (b'{"kind":"step","reward":NaN}', "line 3 .*NaN"),
        (b'{"kind":"step","reward":Infinity}', "line 3 .*Infinity"),
        (b'{"kind":"step","reward":-Infinity}', "line 3 .*-Infinity"),
        (b'["kind", "step"]', "line 3 .*list, not an object"),
        (b"[" * 100_000 + b"]" * 100_000, "line 3 .*nested too deeply"),
        (b'{"kind":"\xff"}', "line 3 .*utf-8"),
        (b"", "line 3 "),  # a blank line in the middle
    ],
)
def test_a_bad_line_before_the_last_raises_log_error_naming_file_and_line(
    tmp_path, bad_line, match
):
    path = tmp_path / "log.jsonl"
    path.write_bytes(
        line_of(step_record(0))
        + line_of(step_record(1))
        + bad_line
        + b"\n"
        + line_of(step_record(2))
    )
    with pytest.raises(LogError, match=rf"log\.jsonl {match}"):
        read_log(path)


def test_a_line_longer_than_max_line_bytes_is_a_bad_line_even_when_last(tmp_path):
    path = tmp_path / "log.jsonl"
    long_record = {"kind": "note", "text": "x" * 500}
    write_lines(path, [step_record(0), long_record])
    with pytest.raises(LogError, match=r"line 2 .*max_line_bytes=300"):
        read_log(path, max_line_bytes=300)
    assert read_log(path, max_line_bytes=600).records == [step_record(0), long_record]


def test_parse_log_bytes_names_its_source(tmp_path):
    data = line_of(step_record(0)) + b"oops\n" + line_of(step_record(1))
    with pytest.raises(LogError, match=r"upload\.jsonl line 2"):
        parse_log_bytes(data, "upload.jsonl")
    assert parse_log_bytes(b"", "empty") == ([], False)


def test_appending_nan_or_a_non_dict_raises_and_writes_nothing(tmp_path):
    path = tmp_path / "log.jsonl"
    log = SessionLog(path)
    log.append(step_record(0))
    with pytest.raises(ValueError, match="JSON compliant"):
        log.append({"kind": "step", "q": float("nan")})
    with pytest.raises(TypeError, match="must be a dict, got list"):
        log.append([1, 2])  # type: ignore[arg-type]
    log.close()
    assert read_log(path) == ([step_record(0)], False)
    assert log.lines_written == 1


def test_close_is_idempotent_and_a_closed_log_refuses_appends(tmp_path):
    log = SessionLog(tmp_path / "log.jsonl")
    log.close()
    log.close()
    with pytest.raises(ValueError, match="is closed"):
        log.append(step_record(0))
    with pytest.raises(ValueError, match="is closed"):
        log.sync()


@pytest.mark.parametrize("sync_every", [-1.0, float("nan"), float("inf")])
def test_sync_every_must_be_finite_and_not_negative(tmp_path, sync_every):
    with pytest.raises(ValueError, match="sync_every"):
        SessionLog(tmp_path / "log.jsonl", sync_every=sync_every)


def test_fsync_runs_every_sync_every_seconds_and_at_every_sync(tmp_path, monkeypatch):
    calls = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append(fd), real_fsync(fd)))
    clock = [100.0]
    monkeypatch.setattr(logs.time, "monotonic", lambda: clock[0])
    log = SessionLog(tmp_path / "log.jsonl", sync_every=1.0)
    calls.clear()  # the new file's directory entry was synced
    log.append(step_record(0))
    clock[0] += 0.5
    log.append(step_record(1))
    assert calls == []  # under a second since the open
    clock[0] += 0.6
    log.append(step_record(2))
    assert len(calls) == 1
    log.sync()
    assert len(calls) == 2
    log.close()
    assert len(calls) == 3


def test_a_failed_write_is_rolled_back_so_no_half_line_remains(tmp_path, monkeypatch):
    path = tmp_path / "log.jsonl"
    log = SessionLog(path, sync_every=0)
    log.append(step_record(0))
    real_write = os.write

    def half_then_disk_full(fd: int, data: bytes) -> int:
        real_write(fd, bytes(data[: len(data) // 2]))
        monkeypatch.setattr(os, "write", real_write)  # only the first write fails
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "write", half_then_disk_full)
    with pytest.raises(OSError, match="No space left"):
        log.append(step_record(1))
    log.append(step_record(2))
    log.close()
    assert read_log(path) == ([step_record(0), step_record(2)], False)
    assert log.lines_written == 2


CHILD = """
import sys
from pathlib import Path
from server.logs import SessionLog
from tests.server.test_logs import step_record
log = SessionLog(Path(sys.argv[1]), sync_every=0.05)
index = 0
while True:
    for _ in range(100):
        log.append(step_record(index))
        index += 1
    log.sync()
    print(index, flush=True)
"""


def test_a_log_killed_mid_write_reads_back_everything_synced(tmp_path):
    path = tmp_path / "log.jsonl"
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path)],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    watchdog = threading.Timer(10.0, child.kill)  # never hang the suite on a stuck child
    watchdog.start()
    try:
        first = child.stdout.readline()
        assert first, f"the writer died before its first sync: {child.stderr.read()}"
        time.sleep(0.8)
        child.send_signal(signal.SIGKILL)
        rest, _ = child.communicate(timeout=5)
    finally:
        watchdog.cancel()
    assert child.returncode == -signal.SIGKILL
    printed = [line for line in (first + rest).splitlines(keepends=True) if line.endswith("\n")]
    synced = int(printed[-1])
    assert synced >= 100

    records = read_quietly(path).records
    assert len(records) >= synced
    assert records == [step_record(i) for i in range(len(records))]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TornTailWarning)
        log = SessionLog(path)
    log.append(step_record(len(records)))
    log.close()
    assert read_log(path) == ([step_record(i) for i in range(len(records) + 1)], False)


# ---------------------------------------------------------------------------------------------
# atomic_write_bytes


def test_atomic_write_replaces_the_content_and_leaves_no_temp_file(tmp_path):
    path = tmp_path / "manifest.json"
    atomic_write_bytes(path, b"old")
    atomic_write_bytes(path, b"new content")
    assert path.read_bytes() == b"new content"
    assert sorted(os.listdir(tmp_path)) == ["manifest.json"]


def test_a_failed_atomic_write_keeps_the_old_file_and_removes_the_temp(tmp_path, monkeypatch):
    path = tmp_path / "learner.npz"
    path.write_bytes(b"old")

    def refuse(source: str, target: str) -> None:
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(OSError, match="Input/output"):
        atomic_write_bytes(path, b"new")
    assert path.read_bytes() == b"old"
    assert sorted(os.listdir(tmp_path)) == ["learner.npz"]


def test_atomic_write_into_a_missing_folder_says_to_create_it(tmp_path):
    with pytest.raises(FileNotFoundError, match="create the folder"):
        atomic_write_bytes(tmp_path / "absent" / "x.json", b"{}")


# ---------------------------------------------------------------------------------------------
# Bundles

EVENTS = [{"kind": "episode_start", "episode": 0}, {"kind": "phase", "phase": 2}]


def session_records() -> list[dict]:
    return [EVENTS[0]] + [step_record(i) for i in range(6)] + [EVENTS[1]]


def manifest_for(records: list[dict]) -> dict:
    steps = sum(record["kind"] == "step" for record in records)
    return {
        "format": "jaql-session",
        "format_version": 1,
        "world": "mountain_car",
        "learner": "hedger",
        "parameters": {"alpha": 0.2, "gamma": 0.99},
        "counts": {"records": len(records), "steps": steps},
    }


def npz_bytes() -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, points=np.arange(12.0).reshape(4, 3), values=np.array([0.5, -1.25]))
    return buffer.getvalue()


def saved_bundle(tmp_path: Path, records: list[dict] | None = None) -> bytes:
    records = session_records() if records is None else records
    path = tmp_path / "saved.jsonl"
    write_lines(path, records)
    evaluations = [{"episode": 1, "return": -12.5, "success": True}]
    return write_bundle(path, manifest_for(records), evaluations, npz_bytes())


def members_of(bundle: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(bundle)) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def zip_of(members: list[tuple[str, bytes]]) -> bytes:
    buffer = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # zipfile warns on duplicate names
        with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
            for name, data in members:
                archive.writestr(name, data)
    return buffer.getvalue()


def patch_central_header(bundle: bytes, name: str, offset: int, value: int, size: int) -> bytes:
    """``bundle`` with a field of ``name``'s central directory entry overwritten (little end)."""
    data = bytearray(bundle)
    start = data.find(b"PK\x01\x02")
    while start >= 0:
        name_length = int.from_bytes(data[start + 28 : start + 30], "little")
        if data[start + 46 : start + 46 + name_length] == name.encode():
            data[start + offset : start + offset + size] = value.to_bytes(size, "little")
            return bytes(data)
        start = data.find(b"PK\x01\x02", start + 4)
    raise LookupError(f"{name} is not in the central directory")


def test_a_bundle_round_trips_manifest_records_evaluations_and_learner(tmp_path):
    records = session_records()
    path = tmp_path / "log.jsonl"
    write_lines(path, records)
    evaluations = [
        {"episode": 1, "return": -12.5, "note": "first"},
        {"episode": 2, "return": 3.25, "success": None, "extra": "x", "ratio": 1 / 3},
    ]
    bundle = write_bundle(path, manifest_for(records), evaluations, npz_bytes())

    with zipfile.ZipFile(io.BytesIO(bundle)) as archive:
        assert tuple(archive.namelist()) == BUNDLE_MEMBERS
        assert {info.compress_type for info in archive.infolist()} == {zipfile.ZIP_DEFLATED}
    result = read_bundle(bundle)
    assert result.manifest == manifest_for(records)
    assert result.records == records
    assert result.evaluations == [
        {"episode": 1.0, "return": -12.5, "note": "first", "success": None, "extra": None,
         "ratio": None},
        {"episode": 2.0, "return": 3.25, "note": None, "success": None, "extra": "x",
         "ratio": 1 / 3},
    ]  # fmt: skip
    assert result.learner_npz == npz_bytes()
    with np.load(io.BytesIO(result.learner_npz)) as arrays:
        np.testing.assert_array_equal(arrays["points"], np.arange(12.0).reshape(4, 3))


def test_write_bundle_leaves_out_a_torn_tail_and_empty_evaluations_read_back_empty(tmp_path):
    records = session_records()
    path = tmp_path / "log.jsonl"
    write_lines(path, records, tail=line_of(step_record(99))[:30])
    bundle = write_bundle(path, manifest_for(records), [], b"")
    assert members_of(bundle)["log.jsonl"] == b"".join(line_of(r) for r in records)
    assert members_of(bundle)["evaluations.csv"] == b""
    result = read_bundle(bundle)
    assert (result.records, result.evaluations, result.learner_npz) == (records, [], b"")


def test_write_bundle_refuses_nan_in_the_manifest_or_evaluations(tmp_path):
    path = tmp_path / "log.jsonl"
    write_lines(path, [])
    manifest = manifest_for([])
    with pytest.raises(ValueError, match="row 2 column 'return' is nan"):
        write_bundle(path, manifest, [{"return": 1.0}, {"return": float("nan")}], b"")
    manifest["parameters"]["alpha"] = float("inf")
    with pytest.raises(ValueError, match="JSON compliant"):
        write_bundle(path, manifest, [], b"")


def test_a_bundle_without_the_optional_members_reads(tmp_path):
    members = members_of(saved_bundle(tmp_path))
    bundle = zip_of([(name, members[name]) for name in ("manifest.json", "log.jsonl")])
    result = read_bundle(bundle)
    assert (result.evaluations, result.learner_npz) == ([], None)
    assert result.records == session_records()


@pytest.mark.parametrize(
    ("name", "match"),
    [
        ("../log.jsonl", r"'\.\./log\.jsonl' contains \"\.\.\""),
        ("/etc/passwd", "is an absolute path"),
        ("sub\\log.jsonl", "contains a backslash"),
        ("C:log.jsonl", "starts with a drive letter"),
        ("logs/", "is a directory"),
        ("notes.txt", "'notes.txt' is not a bundle member"),
        ("log.jsonl", "'log.jsonl' is duplicated"),
    ],
)
def test_a_bundle_with_a_bad_member_name_is_refused_and_nothing_written(
    tmp_path, monkeypatch, name, match
):
    members = members_of(saved_bundle(tmp_path))
    bundle = zip_of([*members.items(), (name, b"payload")])
    (tmp_path / "cwd").mkdir()
    monkeypatch.chdir(tmp_path / "cwd")
    before = sorted(tmp_path.rglob("*"))
    with pytest.raises(BundleError, match=match):
        read_bundle(bundle)
    assert sorted(tmp_path.rglob("*")) == before


@pytest.mark.parametrize("missing", ["log.jsonl", "manifest.json"])
def test_a_bundle_without_its_log_or_manifest_is_refused(tmp_path, missing):
    members = members_of(saved_bundle(tmp_path))
    del members[missing]
    with pytest.raises(BundleError, match=f"has no {missing}"):
        read_bundle(zip_of(list(members.items())))


@pytest.mark.parametrize("data", [b"", b"PK\x03\x04 truncated", b"plain text, not a zip"])
def test_bytes_that_are_not_a_zip_are_refused(data):
    with pytest.raises(BundleError, match="not a zip archive"):
        read_bundle(data)


def test_a_zip_bomb_is_refused_by_its_compression_ratio(tmp_path):
    members = members_of(saved_bundle(tmp_path))
    members["learner.npz"] = bytes(50_000_000)  # about 50 KB deflated: a 1000-fold ratio
    bundle = zip_of(list(members.items()))
    assert len(bundle) < 200_000
    with pytest.raises(BundleError, match=r"'learner\.npz' expands \d+-fold.*zip bomb"):
        read_bundle(bundle)
    assert read_bundle(bundle, BundleLimits(max_ratio=2000.0)).learner_npz == bytes(50_000_000)


def test_a_small_member_may_compress_well(tmp_path):
    members = members_of(saved_bundle(tmp_path))
    members["learner.npz"] = bytes(900_000)  # under 1 MB: no ratio check
    assert read_bundle(zip_of(list(members.items()))).learner_npz == bytes(900_000)


def test_members_over_the_size_limits_are_refused_by_their_headers(tmp_path):
    members = members_of(saved_bundle(tmp_path))
    members["learner.npz"] = os.urandom(5000)
    bundle = zip_of(list(members.items()))
    with pytest.raises(BundleError, match=r"'learner\.npz' is 5000 bytes.*max_member_bytes=4000"):
        read_bundle(bundle, BundleLimits(max_member_bytes=4000))
    total = sum(len(data) for data in members.values())
    with pytest.raises(BundleError, match=rf"{total} bytes uncompressed.*max_total_bytes=6000"):
        read_bundle(bundle, BundleLimits(max_total_bytes=6000))


def test_a_header_that_understates_a_members_size_is_refused(tmp_path):
    members = members_of(saved_bundle(tmp_path))
    members["learner.npz"] = os.urandom(3_000_000)
    bundle = zip_of(list(members.items()))
    lying = patch_central_header(bundle, "learner.npz", offset=24, value=1000, size=4)
    with zipfile.ZipFile(io.BytesIO(lying)) as archive:
        assert archive.getinfo("learner.npz").file_size == 1000  # the forgery took
    with pytest.raises(BundleError, match=r"'learner\.npz' (is corrupt|holds more)"):
        read_bundle(lying)


def test_an_encrypted_member_is_refused(tmp_path):
    bundle = patch_central_header(saved_bundle(tmp_path), "log.jsonl", offset=8, value=1, size=2)
    with pytest.raises(BundleError, match=r"'log\.jsonl' is encrypted"):
        read_bundle(bundle)


def test_a_member_in_an_unsupported_compression_method_is_refused(tmp_path):
    # 97 (WavPack) is a registered method that zipfile cannot read (it would raise
    # NotImplementedError): the reader refuses it by its header, naming the method.
    bundle = patch_central_header(saved_bundle(tmp_path), "log.jsonl", offset=10, value=97, size=2)
    with zipfile.ZipFile(io.BytesIO(bundle)) as archive:
        assert archive.getinfo("log.jsonl").compress_type == 97  # the forgery took
    with pytest.raises(
        BundleError, match=r"'log\.jsonl' uses compression method 97; only stored and deflated"
    ):
        read_bundle(bundle)


def bundle_with(tmp_path: Path, **replace: bytes) -> bytes:
    members = members_of(saved_bundle(tmp_path))
    members.update({name.replace("_", "."): data for name, data in replace.items()})
    return zip_of(list(members.items()))


def manifest_bytes(**changes: object) -> bytes:
    manifest = manifest_for(session_records())
    manifest.update(changes)
    return json.dumps({k: v for k, v in manifest.items() if v is not ...}).encode()


@pytest.mark.parametrize(
    ("manifest", "match"),
    [
        (b"not json", "manifest.json is not strict JSON"),
        (b'{"format": NaN}', "manifest.json is not strict JSON.*NaN"),
        (b"[1, 2]", "holds a JSON list, not an object"),
        (manifest_bytes(format="other"), "\"format\" is 'other'"),
        (manifest_bytes(format_version=2), '"format_version" is 2'),
        (manifest_bytes(format_version=True), '"format_version" is True'),
        (manifest_bytes(world=..., learner=...), "lacks world, learner"),
        (manifest_bytes(parameters=[1]), '"parameters" must be an object'),
        (manifest_bytes(counts=3), '"counts" must be an object'),
        (manifest_bytes(counts={"records": 8}), r'counts\["steps"\] is None'),
        (manifest_bytes(counts={"records": True, "steps": 6}), r'counts\["records"\] is True'),
        (manifest_bytes(counts={"records": 9, "steps": 6}), "records=9, steps=6 but.*8 records"),
        (manifest_bytes(counts={"records": 8, "steps": 5}), "steps=5 but.*6 steps"),
    ],
)
def test_a_bad_manifest_is_refused(tmp_path, manifest, match):
    with pytest.raises(BundleError, match=match):
        read_bundle(bundle_with(tmp_path, manifest_json=manifest))


def test_the_valid_manifest_helper_reads(tmp_path):
    # the oracle for the cases above: only their one change makes them fail
    assert read_bundle(bundle_with(tmp_path, manifest_json=manifest_bytes())).records


def test_a_log_line_with_nan_is_refused(tmp_path):
    log = members_of(saved_bundle(tmp_path))["log.jsonl"].replace(b'"q":0.002', b'"q":NaN', 1)
    assert b"NaN" in log
    with pytest.raises(BundleError, match=r"log\.jsonl line 4 .*NaN"):
        read_bundle(bundle_with(tmp_path, log_jsonl=log))


def test_a_log_line_longer_than_max_line_bytes_is_refused(tmp_path):
    bundle = saved_bundle(tmp_path)
    longest = max(len(line) for line in members_of(bundle)["log.jsonl"].split(b"\n"))
    with pytest.raises(BundleError, match=r"log\.jsonl line \d+ .*max_line_bytes=100"):
        read_bundle(bundle, BundleLimits(max_line_bytes=100))
    assert read_bundle(bundle, BundleLimits(max_line_bytes=longest)).records


def test_a_torn_log_in_a_bundle_is_refused(tmp_path):
    log = members_of(saved_bundle(tmp_path))["log.jsonl"] + b'{"kind":"st'
    with pytest.raises(BundleError, match="torn line"):
        read_bundle(bundle_with(tmp_path, log_jsonl=log))


@pytest.mark.parametrize("record", [{"episode": 1}, {"kind": 3}])
def test_a_record_without_a_string_kind_is_refused(tmp_path, record):
    records = [*session_records(), record]
    log = b"".join(line_of(r) for r in records)
    manifest = manifest_bytes(counts={"records": 9, "steps": 6})
    with pytest.raises(BundleError, match='line 9 has no string "kind"'):
        read_bundle(bundle_with(tmp_path, log_jsonl=log, manifest_json=manifest))


def test_evaluations_with_more_cells_than_the_header_are_refused(tmp_path):
    csv_bytes = b"episode,return\r\n1,2.5\r\n2,3.5,extra\r\n"
    with pytest.raises(BundleError, match=r"evaluations\.csv line 3 has more cells"):
        read_bundle(bundle_with(tmp_path, evaluations_csv=csv_bytes))


def test_only_decimal_numbers_in_evaluations_become_floats(tmp_path):
    csv_bytes = b"a,b,c,d,e,f\r\n1e3,-.5,1_0,nan,007,\r\n"
    result = read_bundle(bundle_with(tmp_path, evaluations_csv=csv_bytes))
    assert result.evaluations == [
        {"a": 1000.0, "b": -0.5, "c": "1_0", "d": "nan", "e": 7.0, "f": None}
    ]
