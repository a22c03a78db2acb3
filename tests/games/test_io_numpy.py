"""games.io's numpy readers: .npy headers read alone, .npz archives weighed member by member before they are read."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest

from games.errors import PayoffError
from games.io import load_npz_bytes, read_npy_header


def _error(problem: str) -> PayoffError:
    return PayoffError(f"archive: {problem}")


def _npz(**arrays: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def _npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, array, allow_pickle=True)
    return buffer.getvalue()


def _zip(members: dict[str, bytes], compression: int = zipfile.ZIP_STORED) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return buffer.getvalue()


def test_an_archive_of_numeric_arrays_loads_exactly():
    arrays = {"count": np.arange(6, dtype=np.int64).reshape(2, 3), "exact": np.array([True, False]),
              "mean": np.linspace(0.0, 1.0, 5), "scalar": np.float32(2.5) * np.ones(())}
    loaded = load_npz_bytes(_npz(**arrays), _error)
    assert sorted(loaded) == sorted(arrays)
    for name, array in arrays.items():
        assert loaded[name].dtype == array.dtype and loaded[name].shape == array.shape
        np.testing.assert_array_equal(loaded[name], array)


def test_a_header_claiming_more_than_the_member_holds_is_refused_before_allocation():
    honest = _npy(np.zeros(2))
    header_end = honest.index(b"\n") + 1
    lying = honest[:header_end].replace(b"(2,)", b"(100000, 100000)").ljust(header_end, b" ")
    lying = lying[: header_end - 1] + b"\n" + honest[header_end:]  # keep the 64-byte header alignment
    with pytest.raises(PayoffError, match=r"archive: array 'big': its header claims shape \(100000, 100000\) "
                                          r"\(80000000000 bytes\) but the archive holds 16 bytes for it"):
        load_npz_bytes(_zip({"big.npy": lying}), _error)


def test_a_compressed_member_that_would_expand_past_the_limit_is_refused_from_its_declared_size():
    bomb = _zip({"zeros.npy": _npy(np.zeros(1_000_000))}, zipfile.ZIP_DEFLATED)
    assert len(bomb) < 20_000
    with pytest.raises(PayoffError, match=r"archive: its arrays would take 8000128 bytes; at most 1000000 are read"):
        load_npz_bytes(bomb, _error, max_bytes=1_000_000)
    assert load_npz_bytes(bomb, _error, max_bytes=10_000_000)["zeros"].shape == (1_000_000,)


@pytest.mark.parametrize("array, dtype", [(np.array([{"a": 1}], dtype=object), "object"), (np.array(["x"]), "<U1")])
def test_members_that_are_not_numbers_are_refused_without_unpickling(array, dtype):
    with pytest.raises(PayoffError, match=rf"archive: array 'bad': dtype {dtype} is not numeric"):
        load_npz_bytes(_zip({"bad.npy": _npy(array)}), _error)


@pytest.mark.parametrize("data, message", [
    (b"not a zip at all", r"archive: not a valid \.npz archive"),
    (b"", r"archive: not a valid \.npz archive"),
])
def test_bytes_that_are_no_archive_are_refused(data, message):
    with pytest.raises(PayoffError, match=message):
        load_npz_bytes(data, _error)


def test_a_member_that_is_no_npy_array_is_refused():
    with pytest.raises(PayoffError, match=r"archive: array 'notes': not a valid \.npy file \(no NumPy header\)"):
        load_npz_bytes(_zip({"notes.npy": b"hello"}), _error)


def test_read_npy_header_reads_the_header_alone():
    data = _npy(np.zeros((3, 4), dtype=np.float32))
    stream = io.BytesIO(data)
    shape, dtype, offset = read_npy_header(stream, _error)
    assert (shape, dtype, offset) == ((3, 4), np.dtype(np.float32), len(data) - 48)
    assert stream.tell() == offset
