"""Hydra overrides written for a shell or for Hydra's parser to read back unchanged."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException

__all__ = ["hydra_override", "resume_override"]


def hydra_override(key: str, value: str | Path) -> str:
    """``key=value`` for Hydra's override parser, with ``value`` read back as this very string.

    A value Hydra reads back unchanged stays bare; any other (a sweep's job dir holds ``=`` and
    ``,``; ``10`` or ``null`` would come back as a number or ``None``) is double-quoted, escaped as
    Hydra's grammar wants: a ``"`` and the backslashes before it or at the end of the value, and
    ``${`` (which Hydra would interpolate).

    Example:
        >>> print(hydra_override("resume", "runs/seed0"), hydra_override("resume", "sweep/0_env=cartpole,seed=0"))
        resume=runs/seed0 resume="sweep/0_env=cartpole,seed=0"
    """
    text = str(value)
    bare = f"{key}={text}"
    try:
        if re.fullmatch(r"[A-Za-z0-9_/.-]+", text) and OverridesParser.create().parse_override(bare).value() == text:
            return bare
    except HydraException:
        pass
    # the backslashes before a '"', a '${' or the end are doubled, and the '"' or '${' escaped
    escaped = re.sub(r'(\\*)("|\$\{|\Z)', lambda m: m.group(1) * 2 + ("\\" + m.group(2) if m.group(2) else ""), text)
    return f'{key}="{escaped}"'


def resume_override(run_dir: str | Path) -> str:
    """``resume=<run_dir>`` as one shell argument that Hydra reads back as ``run_dir``.

    The Hydra quoting is :func:`hydra_override`'s; the shell quotes (single ones) keep ``$`` and spaces.

    Example:
        >>> print(resume_override("runs/seed0"), resume_override("sweep/0_env=cartpole,seed=0"))
        resume=runs/seed0 'resume="sweep/0_env=cartpole,seed=0"'
    """
    return shlex.quote(hydra_override("resume", run_dir))
