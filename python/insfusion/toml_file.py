"""Reading text and TOML files with errors that name them (configurations, dataset.toml, route
files, the text formats of the readers)."""
from __future__ import annotations

import tomllib
from pathlib import Path


def read_bytes(path: Path, error: type[Exception], what: str = "") -> bytes:
    """The bytes of `path`; a file that cannot be read raises `error` naming the file (`what`,
    e.g. " the route", says what could not be read)."""
    try:
        return path.read_bytes()
    except OSError as exc:
        raise error(f"{path}: cannot read{what}: {exc.strerror}") from None


def decode_text(path: Path, data: bytes, error: type[Exception], expected: str) -> str:
    """`data` (the bytes of `path` from its start) as UTF-8 text. Bytes that are not UTF-8 (a binary
    or garbled file) raise `error` naming the file, the line and byte offset of the first one, and
    what was `expected` there."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise error(f"{path}: line {line}: not text (byte 0x{data[exc.start]:02x} at offset "
                    f"{exc.start} is not UTF-8); expected {expected}") from None


def read_text(path: Path, error: type[Exception], expected: str, what: str = "") -> str:
    """The UTF-8 text of `path`, with the errors of read_bytes and decode_text."""
    return decode_text(path, read_bytes(path, error, what), error, expected)


def read_toml(path: Path, error: type[Exception], what: str = "") -> dict:
    """The parsed tables of `path`; an unreadable file, one that is not UTF-8 or invalid TOML
    raises `error` naming the file (`what`, e.g. " the route", says what could not be read)."""
    text = read_text(path, error, "a UTF-8 TOML file", what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None
