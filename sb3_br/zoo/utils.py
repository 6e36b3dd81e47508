"""Small helpers of the zoo: the user-error type, atomic file writes, rl-zoo's run folders, redaction."""

from __future__ import annotations

import glob
import os
import pathlib
import re
from typing import Any

import yaml

from sb3_br.common.utils import atomic_write


class ZooError(Exception):
    """A user error (bad flag, config or input): the CLI prints it on one line and exits with 2."""


def write_text(path: str | os.PathLike, text: str) -> pathlib.Path:
    """Write ``text`` to ``path`` atomically (temporary file, then ``os.replace``)."""
    return atomic_write(path, lambda f: f.write(text.encode("utf-8")))


def write_yaml(path: str | os.PathLike, data: Any) -> pathlib.Path:
    """Dump ``data`` (plain types only) to a YAML file atomically, keys sorted as rl-zoo does."""
    return write_text(path, yaml.safe_dump(data, sort_keys=True, default_flow_style=False))


def get_latest_run_id(log_path: str | os.PathLike, env_key: str) -> int:
    """Highest ``n`` of the folders ``{log_path}/{env_key}_{n}`` (0 when there is none), as rl-zoo."""
    max_run_id = 0
    for path in glob.glob(os.path.join(glob.escape(os.fspath(log_path)), f"{glob.escape(env_key)}_[0-9]*")):
        suffix = os.path.basename(path)[len(env_key) + 1 :]
        if suffix.isdigit() and os.path.isdir(path):
            max_run_id = max(max_run_id, int(suffix))
    return max_run_id


def create_run_folder(log_path: str | os.PathLike, env_key: str) -> pathlib.Path:
    """Create and return the next ``{log_path}/{env_key}_{n}``; safe against concurrent runs."""
    os.makedirs(log_path, exist_ok=True)
    run_id = get_latest_run_id(log_path, env_key) + 1
    while True:
        path = pathlib.Path(log_path, f"{env_key}_{run_id}")
        try:
            path.mkdir()  # exist_ok=False: two runs started together never share a folder
            return path
        except FileExistsError:
            run_id += 1


def first_line(exc: BaseException) -> str:
    """The first non-empty line of an exception's message (SQLAlchemy's run over many lines)."""
    for line in str(exc).splitlines():
        if line.strip():
            return line.strip()
    return type(exc).__name__


# ``scheme://user:password@`` (the password runs to the last ``@`` before a blank or a quote, so a
# password with a raw ``@`` is hidden whole) and ``password=...`` in a query string or conninfo.
_URL_PASSWORD = re.compile(r"(?P<head>\b[A-Za-z][A-Za-z0-9+.\-]*://[^\s:/@'\"]*:)[^\s'\"]*@")
_PARAM_PASSWORD = re.compile(r"(?P<head>\b(?:password|passwd|pwd)=)[^\s&'\"]*", re.IGNORECASE)


def redact(value: Any) -> Any:
    """``value`` with the password of every ``scheme://user:password@host`` URL (and every
    ``password=...`` parameter) replaced by ``***``: for messages, logs, ``args.yml`` and ``command.txt``.

    :param value: a URL, a command line, any message, or a dict / list / tuple of them (redacted
        item by item); anything else is returned as it is
    :return: the same value without credentials
    """
    if isinstance(value, str):
        return _PARAM_PASSWORD.sub(r"\g<head>***", _URL_PASSWORD.sub(r"\g<head>***@", value))
    if isinstance(value, dict):
        return {k: redact(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(redact(v) for v in value)
    return value
