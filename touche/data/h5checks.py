"""What an HDF5 file may hold before its data is read, and libhdf5's errors as one line.

:func:`layout_problem` walks every link and object of an open file, reading no data, and
refuses what a shared dataset must never do: external links and soft links (a loop, or a
path into another file), external storage (a dataset whose bytes are another file on the
reader's disk), virtual datasets, filters other than deflate/shuffle/fletcher32/lzf (any other
id makes libhdf5 look for a plugin to load), and sizes the file cannot back: a dataset may
claim no more bytes than it stores (times the deflate ratio when compressed), a chunk or an
attribute no more than the limits of :mod:`touche.data.limits`.

:func:`hdf5_errors` turns what h5py raises on a damaged file (``OSError``, ``KeyError``,
``RuntimeError``, ``ValueError``, ``TypeError``) into a :class:`DatasetError` naming the file.
:func:`read_everything` reads every attribute and every dataset in bounded blocks: the
isolated first read (:mod:`touche.data.probe`) runs it so that a file that makes libhdf5 loop
or crash does so in a child process.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from contextlib import contextmanager

import h5py
import numpy as np

from touche import ToucheError
from touche.data.limits import hint, limit
from touche.data.names import printable

FILTERS = {1: "deflate", 2: "shuffle", 3: "fletcher32", 32000: "lzf"}
_COMPRESSING = {1, 32000}
SLACK_BYTES = 4096  # a tiny dataset may be stored compact or in its object header
LEFT_OVER_SLACK_BYTES = 16 << 20  # a killed live writer may leave its last block resized, unwritten
READ_BLOCK_BYTES = 16 << 20


class DatasetError(ToucheError):
    """A dataset file that cannot be used, with the file and the problem named."""

    def __init__(self, path: str | os.PathLike, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


def hdf5_message(e: BaseException) -> str:
    """The first line of an h5py error, without its 'Unable to synchronously' preamble."""
    text = str(e.args[0] if isinstance(e, KeyError) and e.args else e).splitlines()
    msg = text[0] if text else type(e).__name__
    for noise in ("Unable to synchronously ", "Can't synchronously "):
        msg = msg.replace(noise, "")
    return printable(msg)


@contextmanager
def hdf5_errors(path: str | os.PathLike, where: str = "") -> Iterator[None]:
    """Raise what h5py raises on damaged data as one :class:`DatasetError` line."""
    try:
        yield
    except ToucheError:
        raise
    except (OSError, RuntimeError, KeyError, ValueError, TypeError) as e:
        at = f" in {printable(where)}" if where else ""
        raise DatasetError(path, f"damaged HDF5 data{at} ({hdf5_message(e)})") from None


def no_plugins() -> None:
    """Empty libhdf5's plugin search path: a filter id in a file must never load a library."""
    while h5py.h5pl.size():
        h5py.h5pl.remove(0)


# --- the layout walk -------------------------------------------------------------------------
def _link_problem(f: h5py.File) -> str | None:
    """The first soft or external link of ``f`` (libhdf5 walks the links, cycles included)."""
    max_objects = limit("max_objects")
    count = 0

    def visit(path: str, link) -> str | None:
        nonlocal count
        count += 1
        if count > max_objects:
            return f"holds more than {max_objects:,} links ({hint('max_objects')})"
        if isinstance(link, h5py.ExternalLink):
            return (f"/{printable(path)} is an external link to {printable(link.filename)}:{printable(link.path)}; "
                    "Touché files must not point into other files")
        if isinstance(link, h5py.SoftLink):
            return f"/{printable(path)} is a soft link to {printable(link.path)}; Touché files use no soft links (they can loop)"
        return None

    return f.visititems_links(visit)


def _objects(f: h5py.File) -> list[tuple[str, h5py.HLObject]]:
    """(path, object) of every object under ``f``, each once (hard links to it or not)."""
    found: list[tuple[str, h5py.HLObject]] = []
    f.visititems(lambda path, obj: found.append(("/" + path, obj)))
    return found


def _attribute_problem(path: str, obj: h5py.HLObject) -> str | None:
    n = h5py.h5o.get_info(obj.id).num_attrs
    if n > limit("max_attributes"):
        return f"{printable(path) or '/'} has {n:,} attributes ({hint('max_attributes')})"
    max_bytes = limit("max_attribute_bytes")
    for name in obj.attrs:
        aid = obj.attrs.get_id(name)
        claimed = math.prod(aid.shape or ()) * aid.dtype.itemsize
        if max(claimed, aid.get_storage_size()) > max_bytes:
            return f"attribute {printable(name)!r} of {printable(path) or '/'} is larger than {max_bytes:,} bytes ({hint('max_attribute_bytes')})"
    return None


def dataset_problem(path: str, ds: h5py.Dataset, file_size: int, slack: int = SLACK_BYTES) -> str | None:
    """Why ``ds`` must not be read, or ``None`` (no data is read). ``slack``: bytes a dataset may
    claim beyond what it stores (fill values; a killed writer's last block)."""
    where = printable(path)
    dcpl = ds.id.get_create_plist()
    if dcpl.get_layout() == h5py.h5d.VIRTUAL:
        return f"{where} is a virtual dataset (its data would come from other files)"
    if dcpl.get_external_count():
        name = printable(dcpl.get_external(0)[0].decode("utf-8", "replace"))
        return f"{where} stores its data in the external file {name!r}; Touché files keep every byte inside"
    filters = [dcpl.get_filter(i)[0] for i in range(dcpl.get_nfilters())]
    unknown = [f for f in filters if f not in FILTERS]
    if unknown:
        return f"{where} uses HDF5 filter {unknown[0]}, which this reader refuses (allowed: {', '.join(FILTERS.values())})"
    shape = ds.shape or ()
    logical = math.prod(shape) * ds.dtype.itemsize
    if ds.chunks is not None:
        chunk = math.prod(ds.chunks) * ds.dtype.itemsize
        if chunk > limit("max_chunk_bytes"):
            return f"{where} has chunks of {chunk:,} bytes ({hint('max_chunk_bytes')})"
    present = min(ds.id.get_storage_size(), file_size)
    ratio = limit("max_compression_ratio") if set(filters) & _COMPRESSING else 1
    if logical > present * ratio + slack:
        return (f"{where} claims {logical:,} bytes of data ({'x'.join(map(str, shape))}) but the file holds "
                f"{present:,} bytes of it: truncated, damaged or absurd")
    return None


def layout_problem(f: h5py.File, file_size: int, slack: int = SLACK_BYTES) -> str | None:
    """The first thing in ``f`` that a shared Touché file must not hold, or ``None``."""
    problem = _link_problem(f) or _attribute_problem("", f)
    if problem:
        return problem
    for path, obj in _objects(f):
        problem = _attribute_problem(path, obj)
        if problem is None and isinstance(obj, h5py.Dataset):
            problem = dataset_problem(path, obj, file_size, slack)
        if problem:
            return problem
    return None


# --- the isolated first read -----------------------------------------------------------------
def read_everything(f: h5py.File) -> None:
    """Read every attribute and every dataset of ``f`` in blocks of ~16 MB (nothing is kept)."""
    for name in f.attrs:
        f.attrs[name]
    for _, obj in _objects(f):
        for name in obj.attrs:
            obj.attrs[name]
        if isinstance(obj, h5py.Dataset) and obj.shape:
            row = max(1, math.prod(obj.shape[1:]) * obj.dtype.itemsize)
            step = max(1, READ_BLOCK_BYTES // row)
            for start in range(0, obj.shape[0], step):
                np.asarray(obj[start:start + step])
        elif isinstance(obj, h5py.Dataset) and obj.shape == ():
            obj[()]
