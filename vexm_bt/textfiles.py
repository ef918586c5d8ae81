"""Read a user's text file: bounded in size, strict UTF-8, one clear error line otherwise."""

from __future__ import annotations

import codecs
import os
import stat
from pathlib import Path

from vexm_bt import input_limits
from vexm_bt.errors import VexmError

_SAVE = "save it as UTF-8 text"
# Byte-order marks of encodings that are not UTF-8 (UTF-32 first: its LE mark starts like UTF-16's).
_FOREIGN_BOMS = (
    (codecs.BOM_UTF32_LE, "UTF-32"), (codecs.BOM_UTF32_BE, "UTF-32"),
    (codecs.BOM_UTF16_LE, "UTF-16"), (codecs.BOM_UTF16_BE, "UTF-16"),
)
_MAGIC = ((b"\x1f\x8b", "gzip-compressed", "decompress it first, e.g. with gunzip"),
          (b"PK\x03\x04", "a zip archive", "extract the file from it"),
          (b"BZh", "bzip2-compressed", "decompress it first, e.g. with bunzip2"),
          (b"\xfd7zXZ\x00", "xz-compressed", "decompress it first, e.g. with unxz"))


def read_text(path: str | Path, what: str = "file", missing_fix: str = "check the path") -> str:
    """The text of ``path``; a VexmError naming the file (and the line of a bad byte) otherwise.

    A leading UTF-8 byte-order mark is dropped. ``what`` names the file in errors ("tree file").
    """
    src = str(path)
    limit = input_limits.FILE_BYTES.value()
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):  # a FIFO or a device would block or never end
            raise VexmError(f"the {what} is not a regular file", source=src, fix="give the path of a text file")
        if info.st_size > limit:
            raise _too_big(what, src, limit)
        with open(path, "rb") as f:
            data = f.read(limit + 1)  # the file may have grown since stat
    except FileNotFoundError:
        raise VexmError(f"{what} not found", source=src, fix=missing_fix) from None
    except OSError as exc:  # a folder, no permission, a symlink loop
        raise VexmError(f"cannot read the {what}: {exc.strerror or exc}", source=src,
                        fix="check the path and its permissions") from None
    if len(data) > limit:
        raise _too_big(what, src, limit)
    return decode(data, src, what)


def decode(data: bytes, source: str, what: str = "file") -> str:
    """Strict UTF-8 (an optional UTF-8 BOM); an error naming the line and byte offset otherwise."""
    for magic, kind, fix in _MAGIC:
        if data.startswith(magic):
            raise VexmError(f"the {what} is {kind}, not text", source=source, line=1, fix=fix)
    for bom, name in _FOREIGN_BOMS:
        if data.startswith(bom):
            raise VexmError(f"the {what} is {name} text (it starts with a {name} byte-order mark), not UTF-8",
                            source=source, line=1, fix=_SAVE)
    skip = len(codecs.BOM_UTF8) if data.startswith(codecs.BOM_UTF8) else 0
    nul = data.find(b"\x00", skip)
    if nul >= 0:  # valid UTF-8, but no text file holds one: binary data, or UTF-16 without a mark
        raise _bad_byte(data, nul, source, what, "a NUL byte", _SAVE + "; it may be binary, or UTF-16 without a byte-order mark")
    try:
        return data[skip:].decode("utf-8")
    except UnicodeDecodeError as exc:
        offset = skip + exc.start
        raise _bad_byte(data, offset, source, what, f"byte 0x{data[offset]:02x}",
                        _SAVE + "; it may be Latin-1, CP-1252 or binary") from None


def _bad_byte(data: bytes, offset: int, source: str, what: str, which: str, fix: str) -> VexmError:
    line = data.count(b"\n", 0, offset) + 1
    return VexmError(f"the {what} is not UTF-8 text: {which} at byte offset {offset}", source=source, line=line, fix=fix)


def _too_big(what: str, source: str, limit: int) -> VexmError:
    return VexmError(f"the {what} is larger than {limit} bytes", source=source,
                     fix=f"check it is the right file, or {input_limits.FILE_BYTES.fix(limit)}")
