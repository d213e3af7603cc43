"""Saved solutions and action sets as files: ``AuxiliarySolution.load``
reads through the library's reader and checks every size before it reads
and every field after; ``save`` writes through the library's atomic writer
(the one ``atx`` uses) and never writes what ``load`` refuses; a run whose
values diverge is an error; ``ActionSet.from_json`` takes bytes and refuses
relevance it cannot normalise."""

import io
import json
import os
import stat
import struct
import threading
import tracemalloc
import zipfile
import zlib

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at
from action_transfer import _core

from test_callback import Corridor


def corridor():
    return gym.wrappers.TimeLimit(Corridor(), 50)


@pytest.fixture(scope="module")
def solution():
    return at.solve_auxiliary(corridor(), episodes=50, seed=1)


@pytest.fixture()
def saved(solution, tmp_path):
    """A saved solution, and its metadata and values as numpy reads them."""
    path = tmp_path / "s.npz"
    solution.save(path)
    with np.load(path) as doc:
        return path, json.loads(str(doc["meta"])), np.asarray(doc["q"])


def npy(array):
    b = io.BytesIO()
    np.save(b, array)
    return b.getvalue()


def npy_header(shape, descr="<f4"):
    b = io.BytesIO()
    np.lib.format.write_array_header_1_0(b, {"descr": descr, "fortran_order": False, "shape": shape})
    return b.getvalue()


def load_error(path):
    with pytest.raises(ValueError) as e:
        at.AuxiliarySolution.load(path)
    return str(e.value)


def test_load_reads_only_a_regular_file_within_the_limit(tmp_path):
    fifo = tmp_path / "fifo.npz"
    os.mkfifo(fifo)
    errors = []

    def load():
        try:
            at.AuxiliarySolution.load(fifo)
        except ValueError as e:
            errors.append(str(e))

    # np.load opened the FIFO and waited for a writer forever.
    reader = threading.Thread(target=load, daemon=True)
    reader.start()
    reader.join(10)
    assert not reader.is_alive(), "load blocked on a FIFO"
    assert errors == [f"{fifo}: a FIFO, not a regular file"]
    zero = tmp_path / "zero.npz"
    zero.symlink_to("/dev/zero")
    assert load_error(zero) == f"{zero}: a device, not a regular file"
    assert load_error(tmp_path) == f"{tmp_path}: a directory, not a regular file"
    # A file over the limit is refused before a byte of it is read.
    sparse = tmp_path / "sparse.npz"
    with open(sparse, "wb") as f:
        f.truncate(_core.SOLUTION_LIMIT + 1)
    assert load_error(sparse) == f"{sparse}: {_core.SOLUTION_LIMIT + 1} bytes, over the limit of 1 GiB for a saved solution"
    with pytest.raises(FileNotFoundError, match="absent.npz"):
        at.AuxiliarySolution.load(tmp_path / "absent.npz")
    with pytest.raises(ValueError, match="^features: expected the feature hook .a function., found 3$"):
        at.AuxiliarySolution.load(tmp_path / "absent.npz", features=3)


def test_sizes_are_checked_before_anything_is_decompressed_or_allocated(saved, tmp_path):
    path, meta, q = saved
    meta_npy = npy(np.asarray(json.dumps(meta)))
    # A header claiming 10^10 values (numpy allocated 40 GB for it).
    claims = tmp_path / "claims.npz"
    with zipfile.ZipFile(claims, "w") as z:
        z.writestr("meta.npy", meta_npy)
        z.writestr("q.npy", npy_header((10**10,)) + b"\0" * 16)
    assert load_error(claims) == (
        f"{claims}: damaged auxiliary solution (q: expected 6 x 8 float32 values (192 bytes) for the layout, "
        "found shape (10000000000,) in 16 bytes)"
    )
    # A member declared larger than a solution may be: refused from its size.
    declared = tmp_path / "declared.npz"
    with zipfile.ZipFile(declared, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("meta.npy", meta_npy)
        z.writestr("q.npy", npy(q))
    raw = declared.read_bytes()
    entry = raw.rfind(b"PK\x01\x02")  # q.npy's entry in the central directory
    declared.write_bytes(raw[: entry + 24] + struct.pack("<L", 0xFFFFFFF0) + raw[entry + 28:])
    assert "over the limit of 1073741824 bytes for a saved solution" in load_error(declared)
    # A deflate bomb that lies about its size: 512 MiB of zeros behind a
    # member declared as the 6 x 8 values (and checksummed as them). It is
    # read no further than the declared size, in a few MB: what it declares
    # is what loads.
    bomb = tmp_path / "bomb.npz"
    header = npy_header((48,))
    squeeze = zlib.compressobj(9, zlib.DEFLATED, -15)
    stream = squeeze.compress(header) + b"".join(squeeze.compress(b"\0" * (1 << 24)) for _ in range(32))
    stream += squeeze.flush()
    with zipfile.ZipFile(bomb, "w") as z:
        z.writestr("meta.npy", meta_npy)
        info = zipfile.ZipInfo("q.npy")
        info.compress_type = zipfile.ZIP_DEFLATED
        z.writestr(info, header + b"\0" * 192)
    raw = bomb.read_bytes()
    honest = zlib.compressobj(zlib.Z_DEFAULT_COMPRESSION, zlib.DEFLATED, -15)
    placeholder = honest.compress(header + b"\0" * 192) + honest.flush()
    at_ = raw.index(placeholder)
    raw = raw[:at_] + stream + raw[at_ + len(placeholder):]
    local = raw.rfind(b"PK\x03\x04", 0, at_)
    raw = raw[: local + 18] + struct.pack("<L", len(stream)) + raw[local + 22:]
    entry = raw.rfind(b"PK\x01\x02")
    raw = raw[: entry + 20] + struct.pack("<L", len(stream)) + raw[entry + 24:]
    end = raw.rfind(b"PK\x05\x06")
    offset = struct.unpack("<L", raw[end + 16: end + 20])[0] + len(stream) - len(placeholder)
    bomb.write_bytes(raw[: end + 16] + struct.pack("<L", offset) + raw[end + 20:])
    tracemalloc.start()
    try:
        loaded = at.AuxiliarySolution.load(bomb)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert loaded.q.shape == (6, 8) and not loaded.q.any()
    assert peak < 50 << 20, peak
    # Changed behind its checksum, it is refused.
    changed = bytearray(bomb.read_bytes())
    changed[raw.rfind(b"PK\x01\x02") + 16] ^= 1
    bomb.write_bytes(bytes(changed))
    assert load_error(bomb).startswith(f"{bomb}: damaged auxiliary solution (Bad CRC-32 for file 'q.npy')")
    # A directory of thousands of entries is refused before zipfile reads it.
    many = tmp_path / "many.npz"
    with zipfile.ZipFile(many, "w") as z:
        for i in range(5000):
            z.writestr(f"f{i}", b"")
    assert "a zip of 5000 entries" in load_error(many)
    other = tmp_path / "other.npz"
    np.savez(other, q=q, meta=np.asarray(json.dumps(meta)), extra=q)
    assert "a zip of 3 entries" in load_error(other)


def _mutated(meta, **changes):
    m = json.loads(json.dumps(meta))
    m.update(changes)
    return m


def test_every_field_of_the_metadata_is_checked(saved, tmp_path):
    path, meta, q = saved
    d = meta["diagnostics"]
    block = d["curve"][0]
    cases = [
        (dict(diagnostics="x"), "meta.diagnostics: expected an object, found 'x'"),
        (dict(diagnostics={**d, "warnings": "x"}), "meta.diagnostics.warnings: expected a list, found 'x'"),
        (dict(diagnostics={**d, "warnings": [1]}), "meta.diagnostics.warnings[0]: expected a string, found 1"),
        (dict(diagnostics={**d, "episodes": -1}), "meta.diagnostics.episodes: expected an integer of at least 0"),
        (dict(diagnostics={**d, "terminates": 1}), "meta.diagnostics.terminates: expected true or false"),
        (dict(diagnostics={**d, "curve": [{**block, "mean_return": "x"}]}),
         "meta.diagnostics.curve[0].mean_return: expected a number, found 'x'"),
        (dict(diagnostics={**d, "curve": [block, block]}), "meta.diagnostics.curve[1].episode: expected an intege"),
        (dict(diagnostics={**d, "curve": [{**block, "terminated": 2}]}),
         "meta.diagnostics.curve[0].terminated: expected a number in [0.0, 1.0], found 2"),
        (dict(diagnostics={**d, "coverage": {**d["coverage"], "untried_only": [8]}}),
         "meta.diagnostics.coverage.untried_only: expected distinct actions of the space of 8, found 8"),
        (dict(actions=[0, 1, 2, 3, 4, 5, 6, 999]), "meta.actions: action 999 is not in the space of 8 actions"),
        (dict(actions=[2, 2, 2, 3, 4, 5, 6, 7]), "meta.actions: action 2 appears twice"),
        (dict(actions=[True]), "meta.actions: expected action indices"),
        (dict(actions=[2**70]), "meta.actions: action 1180591620717411303424 is not in the space"),
        (dict(actions=[]), "meta.actions: a solution has at least one action"),
        (dict(layout='{"kind": "table", "n_states": 0}'), "meta.layout: a table has at least one state"),
        (dict(layout='{"kind": "table"'), "meta.layout: EOF while parsing"),
        (dict(layout='{"kind": "table", "n_states": 6, "counts": [6]}'), "meta.layout: only a tile layout has counts"),
        (dict(layout=5), "meta.layout: expected a string, found 5"),
        (dict(observation={"kind": "discrete", "start": 0, "n": 7}),
         "meta.observation.n: 7 states, but the values are laid out as a table of 6 states"),
        (dict(observation={"kind": "box", "shape": [1]}), "meta.observation.shape: 1 numbers, but the values are laid"),
        (dict(observation={"kind": "othe"}), "meta.observation: expected a discrete, box or features form"),
        (dict(observation={"kind": "discrete", "start": 0, "n": 6, "x": 1}), "meta.observation: unknown key 'x'"),
        (dict(observation=None), "meta.observation: expected a discrete, box or features form, found None"),
        (dict(regular=5), "meta.regular: expected a string, found 5"),
        (dict(regular='{"actions": [{"index": 99, "relevance": 1}]}'), "meta.regular: action index 99 is not in"),
        (dict(rtp="{}"), 'meta.rtp: not an action set: no "actions" key'),
        (dict(space_groups=[]), "meta.space_groups: no groups"),
        (dict(space_groups=[1]), "meta.space_groups[0]: expected a string, found 1"),
        (dict(space_actions="x"), "meta.space_actions: expected a list, found 'x'"),
        (dict(space_actions=[["0", "nope", None]]), "meta.space_actions[0][1]: group 'nope' is not one of"),
        (dict(space_actions=[["0", "0", "p"]]), "meta.space_actions[0][2]: expected a number, found 'p'"),
        (dict(space_actions=[["0", "0", None], ["0", "0", None]]), "meta.space_actions: label \"0\" appears twice"),
        (dict(package=None), "meta.package: expected a string, found None"),
        (dict(extra=1), "meta: unknown key 'extra'"),
        (dict(version=True), "format version True; this package reads 1"),
        (dict(version=2), "format version 2; this package reads 1"),
        (dict(format="x"), "not a saved auxiliary solution (no 'action-transfer auxiliary solution' format)"),
    ]
    for i, (changes, message) in enumerate(cases):
        bad = tmp_path / f"bad{i}.npz"
        np.savez(bad, q=q, meta=np.asarray(json.dumps(_mutated(meta, **changes))))
        text = load_error(bad)
        assert text.startswith(f"{bad}: "), text
        assert message in text, (changes, text)
    missing = tmp_path / "missing.npz"
    np.savez(missing, q=q, meta=np.asarray(json.dumps({k: v for k, v in meta.items() if k != "rtp"})))
    assert load_error(missing) == f"{missing}: meta: no 'rtp' key"
    # Nesting that the JSON parser would recurse through: one ValueError.
    deep = tmp_path / "deep.npz"
    text = json.dumps(_mutated(meta, diagnostics="@")).replace('"@"', "[" * 100_000 + "]" * 100_000)
    np.savez(deep, q=q, meta=np.asarray(text))
    assert "nested too deeply" in load_error(deep)
    for token, message in (("NaN", "NaN is not a JSON number"), ("1e999", "the number 1e999 is out of range")):
        odd = tmp_path / "odd.npz"
        np.savez(odd, q=q, meta=np.asarray(json.dumps(meta).replace('"steps": ', f'"x": {token}, "steps": ', 1)))
        assert message in load_error(odd)
    # The values: a flat float32 array of what the layout holds, all finite.
    for values, message in ((q.astype("<f8"), "q: expected a flat float32 array"),
                            (q.reshape(6, 8), "q: expected a flat float32 array"),
                            (np.full(48, np.nan, dtype="<f4"), "q: values must be finite")):
        wrong = tmp_path / "wrong.npz"
        np.savez(wrong, q=values, meta=np.asarray(json.dumps(meta)))
        assert message in load_error(wrong)


def test_save_never_writes_what_load_refuses(tmp_path):
    sol = at.solve_auxiliary(corridor(), episodes=50, seed=1, rtp=False)
    path = tmp_path / "s.npz"
    for field, value, message in (
        ("diagnostics", "x", "diagnostics: expected an object, found 'x'"),
        ("diagnostics", {"warnings": [float("nan")]}, r"diagnostics.warnings\[0\]: expected a string, found nan"),
        ("diagnostics", {"curve": [{"episode": 1, "mean_return": float("inf"), "mean_steps": 1, "terminated": 0}]},
         r"diagnostics.curve\[0\].mean_return: expected a finite number, found inf"),
        ("observation", {"kind": "box", "shape": [2]}, "observation.shape: 2 numbers, but the values are laid out"),
    ):
        original = getattr(sol, field)
        setattr(sol, field, value)
        with pytest.raises(ValueError, match=message):
            sol.save(path)
        setattr(sol, field, original)
        assert not path.exists()
    # Keys a later library may add to the diagnostics are kept.
    sol.diagnostics = {**sol.diagnostics, "rollouts": {"episodes": 5}}
    sol.save(path)
    assert at.AuxiliarySolution.load(path).diagnostics == sol.diagnostics


def _mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


def test_save_writes_as_atx_writes(solution, tmp_path):
    # Refused, and left as they are: a FIFO, a directory, a device.
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    folder = tmp_path / "folder"
    folder.mkdir()
    targets = [(fifo, "a FIFO"), (folder, "a directory")]
    device = tmp_path / "null"
    try:
        os.mknod(device, stat.S_IFCHR | 0o666, os.makedev(1, 3))
        targets.append((device, "a device"))
    except PermissionError:
        pass
    for target, kind in targets:
        with pytest.raises(ValueError) as e:
            solution.save(target)
        assert str(e.value) == f"{target} exists and is not a regular file ({kind}); refusing to replace it"
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and folder.is_dir() and not any(folder.iterdir())
    if len(targets) == 3:
        assert stat.S_ISCHR(os.lstat(device).st_mode)
    # A link is followed: the file it points to is replaced, the link stays.
    real = tmp_path / "real.npz"
    real.write_bytes(b"old")
    os.chmod(real, 0o664)
    link = tmp_path / "link.npz"
    link.symlink_to("real.npz")
    solution.save(link)
    assert link.is_symlink() and at.AuxiliarySolution.load(real).regular == solution.regular
    # A replaced file keeps its mode; a new one gets 0666 less the umask.
    assert _mode(real) == 0o664
    for umask, mode in ((0o022, 0o644), (0o027, 0o640), (0o077, 0o600)):
        fresh = tmp_path / f"fresh{umask:o}.npz"
        old = os.umask(umask)
        try:
            solution.save(fresh)
        finally:
            os.umask(old)
        assert _mode(fresh) == mode, (oct(umask), oct(_mode(fresh)))
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []  # no temporary left


def test_a_run_whose_values_diverge_is_an_error():
    # 64 copies of the one feature: each update takes 64 steps at once, and
    # the values went to NaN; the set was taken from them without a word.
    hook = (lambda obs: [0] * 64, 1, 64)
    for run in (lambda: at.solve_auxiliary(corridor(), episodes=200, seed=1, features=hook),
                lambda: at.transfer(corridor(), episodes=200, seed=1, features=hook, method="regular"),
                lambda: at.transfer(corridor(), episodes=200, seed=1, features=hook, method="rtp")):
        with pytest.raises(ValueError, match=r"^learner: the auxiliary run diverged: the learned values are not finite "
                                             r"\(NaN or infinite\) at \d+ of the \d+ observations .*give the features "
                                             r"distinct indices"):
            run()
    # Distinct indices learn, and the solution saves and loads.
    sound = at.solve_auxiliary(corridor(), episodes=200, seed=1, features=(lambda obs: [int(obs)], 6, 1))
    assert np.isfinite(sound.q).all()


def test_an_action_set_reads_from_bytes_and_refuses_what_it_cannot_normalise():
    space = at.ActionSpace.plain(3)
    with pytest.raises(ValueError, match='^text: not an action set: no "actions" key$'):
        at.ActionSet.from_json(b"{}", space)
    with pytest.raises(ValueError, match="^text: expected JSON text .a str or bytes., found int$"):
        at.ActionSet.from_json(3, space)
    with pytest.raises(ValueError, match="^text: not an action set: .*line 1 column"):
        at.ActionSet.from_json(b"\xff", space)
    s = at.ActionSet(space, [0, 2], [1.0, 3.0])
    assert at.ActionSet.from_json(s.to_json().encode(), space) == s == at.ActionSet.from_json(s.to_json(), space)
    assert at.ActionSet.from_json(bytearray(s.to_json().encode()), space) == s
    # Two weights of 1e308 sum to infinity: normalised, both became 0, and
    # the set's own document could not be read back.
    huge = b'{"actions": [{"index": 0, "relevance": 1e308}, {"index": 1, "relevance": 1e308}]}'
    with pytest.raises(ValueError, match="^text: relevance must be .*the weights sum to more than the largest number"):
        at.ActionSet.from_json(huge, space)
    with pytest.raises(ValueError, match="sum to more than the largest number"):
        at.ActionSet(space, [0, 1], [1e308, 1e308])
