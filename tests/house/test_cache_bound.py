"""The cache folder's bound (``JAXDQN_CACHE_MAX_BYTES``): sizes read, the least recently used
files deleted first, the file just written and everything that is not a program kept."""

import os
import time

import pytest

from jaxdqn import process


@pytest.mark.parametrize(
    ("text", "size"),
    [("4G", 4 * 2**30), ("512M", 512 * 2**20), ("1.5GiB", int(1.5 * 2**30)),
     ("2000000", 2_000_000), ("none", None), ("-1", None)],
)  # fmt: skip
def test_sizes_are_read_with_their_units(text, size):
    assert process.parse_bytes(text, "JAXDQN_CACHE_MAX_BYTES") == size


@pytest.mark.parametrize("text", ["lots", "0", "100K", "-5G", "inf", "nan", ""])
def test_a_bad_size_is_refused_naming_the_setting_and_the_value(text):
    with pytest.raises(ValueError, match=f"JAXDQN_CACHE_MAX_BYTES={text!r}"):
        process.parse_bytes(text, "JAXDQN_CACHE_MAX_BYTES")


@pytest.mark.parametrize(("value", "size"), [(2**20, 2**20), (3 * 2**30, 3 * 2**30), (-1, None)])
def test_an_integer_size_is_read_as_the_text_would_be(value, size):
    assert process.parse_bytes(value, "cache_max_bytes") == size


@pytest.mark.parametrize("value", [1000, "big", False, 4.0e9, 0])
def test_configure_refuses_a_bad_bound_before_applying_anything(value):
    before = process.status()
    with pytest.raises(ValueError, match=f"cache_max_bytes={value!r}"):
        process.configure(cache_max_bytes=value)
    assert process.status() == before


def test_a_folder_that_cannot_be_made_leaves_the_cache_off(tmp_path, monkeypatch, caplog):
    monkeypatch.setattr(process, "_applied", {**process._applied, "cache_dir": str(tmp_path)})
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert process.configure(cache_dir=blocker / "cache")["cache_dir"] is None
    assert "not writable" in caplog.text
    process._applied["cache_dir"] = str(tmp_path)
    assert process.configure(cache_dir=False)["cache_dir"] is None


def _file(path, size, used):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"x" * size)
    os.utime(path, (used, used))
    return path


def test_the_least_recently_used_programs_go_first_until_the_folder_fits(tmp_path):
    mib = 2**20
    store = tmp_path / "programs"
    oldest = _file(tmp_path / "jit_a-1-cache", mib, 100)
    stamp = _file(tmp_path / "jit_a-1-atime", 8, 100)  # JAX's own eviction's stamp, if on
    written = _file(store / "run_groups-2.executable", 2 * mib, 200)  # old, but just written
    middle = _file(store / "run_groups-3.exported", mib, 300)
    recent = _file(tmp_path / "jit_b-4-cache", mib, 400)
    newest = _file(store / "run_groups-5.executable", mib, 500)
    other = _file(tmp_path / "notes.txt", 5 * mib, 50)  # not a program: never counted
    temporary = _file(store / "run_groups-6.exported.123.tmp", mib, time.time())  # being written
    process.trim_cache(tmp_path, 4 * mib, keep=written)
    assert not oldest.exists() and not stamp.exists() and not middle.exists()
    assert all(p.exists() for p in (written, recent, newest, other, temporary))
    process.trim_cache(tmp_path, 2 * mib)  # nothing kept by name: the oldest goes now
    assert not written.exists() and recent.exists() and newest.exists()


def test_a_later_access_counts_as_use(tmp_path):
    mib = 2**20
    read = _file(tmp_path / "programs" / "a.executable", mib, 100)
    os.utime(read, (900, 100))  # read at 900 (its access time), written at 100
    unread = _file(tmp_path / "programs" / "b.executable", mib, 500)
    process.trim_cache(tmp_path, mib)
    assert read.exists() and not unread.exists()


def test_no_bound_deletes_no_program(tmp_path):
    kept = _file(tmp_path / "programs" / "a.exported", 3 * 2**20, 1)
    process.trim_cache(tmp_path, None)
    process.trim_cache(tmp_path / "absent", 2**20)
    assert kept.exists()


@pytest.mark.parametrize("max_bytes", [None, 2**30])
def test_a_killed_writers_temporary_file_goes_whatever_the_bound(tmp_path, max_bytes):
    now = time.time()
    store = tmp_path / "programs"
    killed = _file(store / "a.executable.77.tmp", 10, now - process.STALE_TEMPORARY_SECONDS - 60)
    writing = _file(store / "b.exported.78.tmp", 10, now - 60)
    beside = _file(tmp_path / "c.tmp", 10, 1)  # not the store's: left to its owner
    process.trim_cache(tmp_path, max_bytes)
    assert not killed.exists() and writing.exists() and beside.exists()
