"""Gaps that mutation testing of ``aeproc.core.outputs`` found (docs/mutation.md).

The atomic exchange of a set has a fallback (two renames) that gives the same files, so the
tests of the files alone do not see whether the exchange ran: these tests look at it
directly (the exchange of two folders, its errors) and forbid the fallback where Linux's
``renameat2`` is available.
"""

from __future__ import annotations

import errno
import os
import re
import signal
import threading

import pytest

from aeproc.core import outputs
from aeproc.core.errors import AeprocError
from aeproc.core.outputs import (
    _exchange,
    atomic_dir,
    check_output,
    check_owned_folder,
    terminate_as_interrupt,
)


def _folder(path, text):
    path.mkdir()
    (path / "f.txt").write_text(text)
    return path


def test_exchange_swaps_two_folders_in_place(tmp_path):
    a, b = _folder(tmp_path / "a", "A"), _folder(tmp_path / "b", "B")
    assert _exchange(a, b) is True
    assert ((a / "f.txt").read_text(), (b / "f.txt").read_text()) == ("B", "A")


def test_exchange_of_relative_paths_is_relative_to_the_working_folder(tmp_path, monkeypatch):
    # renameat2 resolves relative paths against AT_FDCWD (the working folder), not fd 0
    _folder(tmp_path / "a", "A")
    _folder(tmp_path / "b", "B")
    monkeypatch.chdir(tmp_path)
    from pathlib import Path

    assert _exchange(Path("a"), Path("b")) is True
    assert (tmp_path / "b" / "f.txt").read_text() == "A"


def test_exchange_errors_carry_errno_message_and_path(tmp_path):
    a = _folder(tmp_path / "a", "A")
    missing = tmp_path / "missing"
    with pytest.raises(OSError, match="No such file") as info:
        _exchange(a, missing)  # exchange needs both paths to exist: ENOENT
    assert info.value.errno == errno.ENOENT
    assert info.value.strerror == os.strerror(errno.ENOENT)
    assert info.value.filename == str(missing)
    assert (a / "f.txt").read_text() == "A"  # nothing moved


def test_exchange_of_a_folder_with_its_own_subfolder_is_not_supported(tmp_path):
    # the kernel answers EINVAL (a folder cannot become its own descendant): "not
    # supported" (False), so the caller's fallback reports the real problem
    a = _folder(tmp_path / "a", "A")
    sub = _folder(a / "sub", "S")
    assert _exchange(a, sub) is False
    assert (sub / "f.txt").read_text() == "S"


def test_exchange_without_renameat2_is_not_supported(tmp_path, monkeypatch):
    a, b = _folder(tmp_path / "a", "A"), _folder(tmp_path / "b", "B")

    def no_libc(*args, **kwargs):
        raise OSError("no libc")

    monkeypatch.setattr(outputs.ctypes, "CDLL", no_libc)
    assert _exchange(a, b) is False
    assert (a / "f.txt").read_text() == "A"  # untouched


def _set(path, owned, text):
    with atomic_dir(path, owned=owned) as tmp:
        for name in owned:
            (tmp / name).write_text(text)


def test_replacing_a_set_uses_the_exchange_not_two_renames(tmp_path, monkeypatch):
    # Linux: the old set is replaced in one renameat2 call; os.rename (the fallback, which
    # leaves a window without the set) must not run
    out = tmp_path / "set"
    _set(out, {"a.txt"}, "old")

    def no_rename(*args):
        raise AssertionError(f"os.rename called: {args}")

    monkeypatch.setattr(os, "rename", no_rename)
    _set(out, {"a.txt"}, "new")
    assert (out / "a.txt").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["set"]


def test_replacing_a_relative_set(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _set("set", {"a.txt"}, "old")
    _set("set", {"a.txt"}, "new")
    assert (tmp_path / "set" / "a.txt").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["set"]


def test_replacing_a_set_without_the_exchange_renames_the_old_one_aside(tmp_path, monkeypatch):
    out = tmp_path / "set"
    _set(out, {"a.txt", "b.txt"}, "old")
    monkeypatch.setattr(outputs, "_exchange", lambda a, b: False)
    _set(out, {"a.txt", "b.txt"}, "new")
    assert [(out / n).read_text() for n in ("a.txt", "b.txt")] == ["new", "new"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["set"]  # the old set removed


def test_a_stale_folder_of_a_dead_writer_is_removed_and_a_live_ones_kept(tmp_path):
    out = tmp_path / "set"
    _set(out, {"a.txt"}, "old")
    # a pid that cannot exist (above any pid_max: the kernel caps it at 2**22), a live one
    # (our parent) and a name that holds no pid
    dead = tmp_path / ".set.new-99999999-abc"
    live = tmp_path / f".set.new-{os.getppid()}-abc"
    odd = tmp_path / ".set.new-notapid-abc"
    for d in (dead, live, odd):
        d.mkdir()
    _set(out, {"a.txt"}, "new")
    assert not dead.exists()
    assert live.exists()  # its writer (our parent process) is alive
    assert odd.exists()  # not a writer's folder: left alone


def test_terminate_as_interrupt_turns_sigterm_into_keyboard_interrupt():
    old = signal.getsignal(signal.SIGTERM)
    try:
        terminate_as_interrupt()
        handler = signal.getsignal(signal.SIGTERM)
        assert callable(handler)
        assert handler not in (signal.SIG_DFL, signal.SIG_IGN)
        with pytest.raises(KeyboardInterrupt, match=f"^signal {int(signal.SIGTERM)}$"):
            handler(signal.SIGTERM, None)
        assert signal.getsignal(signal.SIGINT) is not handler  # SIGINT is left alone
    finally:
        signal.signal(signal.SIGTERM, old)


def test_terminate_as_interrupt_outside_the_main_thread_leaves_signals_alone():
    old = signal.getsignal(signal.SIGTERM)
    errors = []

    def run():
        try:
            terminate_as_interrupt()
        except Exception as exc:
            errors.append(exc)

    t = threading.Thread(target=run)
    t.start()
    t.join()
    assert errors == []
    assert signal.getsignal(signal.SIGTERM) is old


def test_a_stale_folder_that_cannot_be_removed_does_not_stop_the_writer(tmp_path,
                                                                        monkeypatch):
    # removing a dead writer's leftovers is best effort (another user's folder, say)
    out = tmp_path / "set"
    _set(out, {"a.txt"}, "old")
    stale = tmp_path / ".set.new-99999999-abc"
    stale.mkdir()
    real_rmdir = os.rmdir

    def rmdir(path, *args, **kwargs):
        if "99999999" in str(path):
            raise PermissionError(errno.EPERM, "Operation not permitted", str(path))
        return real_rmdir(path, *args, **kwargs)

    monkeypatch.setattr(os, "rmdir", rmdir)
    outputs._remove_stale(out)  # no exception
    assert stale.exists()


def test_every_stale_folder_is_looked_at(tmp_path):
    # names that hold no pid are skipped, not the end of the search: with five of each in
    # one folder, every dead writer's folder goes (the listing order is the file system's)
    out = tmp_path / "set"
    _set(out, {"a.txt"}, "old")
    dead = [tmp_path / f".set.new-{99999990 + i}-abc" for i in range(5)]
    odd = [tmp_path / f".set.new-x{i}-abc" for i in range(5)]
    for d in (*odd, *dead):
        d.mkdir()
    outputs._remove_stale(out)
    assert [d.exists() for d in dead] == [False] * 5
    assert [d.exists() for d in odd] == [True] * 5


# ---------------------------------------------------------------- check_output


def test_an_existing_output_that_is_no_input_is_accepted(tmp_path):
    rec = tmp_path / "rec.h5"
    rec.write_bytes(b"samples")
    out = tmp_path / "cat.csv"
    out.write_text("old catalog")  # replacing an old output is allowed
    assert check_output(out, inputs=[rec]) == out
    assert out.read_text() == "old catalog"  # checking does not touch it


def test_the_output_folder_is_made_with_its_parents(tmp_path):
    out = tmp_path / "a" / "b" / "cat.csv"
    assert check_output(out) == out
    assert (tmp_path / "a" / "b").is_dir()
    assert not out.exists()  # the file itself is not made (nor a folder of its name)
    folder = tmp_path / "c" / "d"
    assert check_output(folder, folder=True) == folder
    assert folder.is_dir()  # with folder=True the path itself is the folder made
    assert sorted(p.name for p in folder.iterdir()) == []  # and the probe is gone


def test_the_probe_is_made_in_the_output_folder(tmp_path, monkeypatch):
    seen = []
    real = outputs.tempfile.mkstemp

    def mkstemp(*args, **kwargs):
        seen.append(kwargs.get("dir"))
        return real(*args, **kwargs)

    monkeypatch.setattr(outputs.tempfile, "mkstemp", mkstemp)
    check_output(tmp_path / "x" / "cat.csv")
    check_output(tmp_path / "y", folder=True)
    assert [str(d) for d in seen] == [str(tmp_path / "x"), str(tmp_path / "y")]


def test_output_messages_name_the_output_and_the_input(tmp_path):
    rec = tmp_path / "rec.h5"
    rec.write_bytes(b"samples")
    want = (f"output {str(rec)!r} is an input of this run ({str(rec)!r}); choose another "
            "output path — inputs are never overwritten")
    with pytest.raises(AeprocError, match=f"^{re.escape(want)}$"):
        check_output(rec, inputs=[rec])  # the default name of the output is "output"
    want = f"catalog {str(tmp_path)!r} is a folder; give a file path"
    with pytest.raises(AeprocError, match=f"^{re.escape(want)}$"):
        check_output(tmp_path, what="catalog")
    blocker = tmp_path / "rec.h5"
    want = (f"cannot write the report into folder {str(blocker)!r}: "
            f"{os.strerror(errno.EEXIST)}")
    with pytest.raises(AeprocError, match=f"^{re.escape(want)}$"):
        check_output(blocker / "r.html", what="report")


# ---------------------------------------------------------------- check_owned_folder


def test_owned_folder_messages(tmp_path):
    f = tmp_path / "a-file"
    f.write_text("x")
    want = f"output folder {str(f)!r} is a file; give a folder path"
    with pytest.raises(AeprocError, match=f"^{re.escape(want)}$"):
        check_owned_folder(f, owned={"a.txt"})
    # the folder's parent is a file: the message names that parent as the output folder
    with pytest.raises(AeprocError, match=f"^{re.escape(want)}$"):
        check_owned_folder(f / "set", owned={"a.txt"})
    for n_foreign, listed in ((3, "f0, f1, f2"), (4, "f0, f1, f2, …")):
        d = tmp_path / f"set{n_foreign}"
        d.mkdir()
        for i in range(n_foreign):
            (d / f"f{i}").write_text("theirs")
        (d / "a.txt").write_text("ours")
        want = (f"output folder {str(d)!r} holds files this command did not write ({listed}); "
                "choose a new or empty folder")
        with pytest.raises(AeprocError, match=f"^{re.escape(want)}$"):
            check_owned_folder(d, owned={"a.txt"})
