"""What the command lines' argument checks share: the usage error, env keyword arguments
(``--env-kwargs KEY:VALUE ...``, one rule set for ``train.py`` and ``evaluate.py``) and whole
numbers."""

from __future__ import annotations

import argparse
import ast
import inspect
from collections.abc import Sequence
from typing import Any

from eye_gym import ENV_ID

NOT_ARGUMENTS: tuple[str, ...] = ("render_mode",)
"""Env arguments a command line does not take (its runs never render)."""


class UsageError(Exception):
    """A bad command line: printed as one ``<prog>: error: ...`` line, exit status 2."""


def env_arguments(env_id: str = ENV_ID) -> list[str]:
    """The keyword arguments of ``env_id``'s env class (for BioEyePlan-v0 its own and, passed
    on, every :class:`eye_gym.envs.BioEyeEnv` argument), without :data:`NOT_ARGUMENTS`.

    Raises:
        gymnasium.error.Error: ``env_id`` is not registered.
    """
    import gymnasium as gym
    from gymnasium.envs.registration import load_env_creator

    import eye_gym  # noqa: F401  (registers the envs)
    from eye_gym.envs.bioeye import BioEyeEnv

    cls = load_env_creator(gym.spec(env_id).entry_point)
    params = inspect.signature(cls).parameters.values()
    names = [p.name for p in params if p.kind is not inspect.Parameter.VAR_KEYWORD]
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        names += [k for k in inspect.signature(BioEyeEnv).parameters if k not in names]
    return [n for n in names if n not in NOT_ARGUMENTS]


def parse_kwargs(items: Sequence[str] | None, flag: str = "--env-kwargs",
                 env_id: str = ENV_ID, check: bool = True) -> dict[str, Any]:
    """``KEY:VALUE`` items as env keyword arguments: each key an argument of ``env_id``
    (:func:`env_arguments`), each value a Python literal (``ast.literal_eval``: numbers,
    strings in quotes, lists, tuples, dicts, True/False/None), and with ``check`` the whole set
    checked by building the env.

    Values must be literals for both command lines: ``train.py`` hands them to the zoo, which
    evaluates them, and a bare word that happened to be a valid string in one command line
    would be a NameError in the other (quote strings: ``cost:'paper-linear'``, in a shell
    ``"cost:'paper-linear'"``).

    Raises:
        UsageError: naming ``flag``, the item and what is allowed: no colon or no key, an
            unknown key, a value that is not a literal, or (``check``) values the env rejects.
    """
    import gymnasium as gym

    if not items:
        return {}
    try:
        allowed = env_arguments(env_id)
    except gym.error.Error as e:
        raise UsageError(f"argument --env: {e}") from None
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = str(item).partition(":")
        if not sep or not key:
            why = "no colon" if not sep else "no key"
            raise UsageError(f"argument {flag}: expected KEY:VALUE, got {item!r} ({why})")
        if key not in allowed:
            raise UsageError(f"argument {flag}: {key!r} is not a {env_id} keyword argument; "
                             f"allowed: {', '.join(allowed)}")
        try:
            out[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
            raise UsageError(f"argument {flag}: value of {key!r} must be a Python literal "
                             f"(quote strings: {key}:'text'), got {value!r}") from None
    if check:
        try:
            gym.make(env_id, disable_env_checker=True, **out).close()
        except (TypeError, ValueError) as e:
            raise UsageError(f"argument {flag}: {e}") from None
    return out


def whole_number(low: int):
    """An argparse ``type``: an integer >= ``low`` (one line naming the value otherwise)."""
    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            n = low - 1
        if n < low:
            raise argparse.ArgumentTypeError(f"must be a whole number >= {low}, got {text!r}")
        return n

    parse.__name__ = f"whole number >= {low}"
    return parse


positive_int = whole_number(1)
nonnegative_int = whole_number(0)
"""Seeds (numpy and Gymnasium take none below 0), run ids, checkpoint steps."""
