"""The package's exceptions; every message says what is wrong and what to do about it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Literal


@dataclass(frozen=True, slots=True)
class Refusal:
    """The one typed "no" inside the control loop, returned, never raised: the estimator's "no strike",
    the striking velocity planner's, the hitting controller's.

    ``reason`` is a short code the caller may branch on and record (``too_few_samples``, ``bad_target``,
    ``bad_input``, ...); ``detail`` says what exactly was wrong, with the values.
    """

    reason: str
    detail: str = ""

    ok: ClassVar[Literal[False]] = False
    """Always False (an answer's ``ok`` is True), for ``if answer.ok`` without isinstance."""


class TTRobotError(Exception):
    """Base class of every error ttrobot raises on purpose (the CLI turns these into exit code 2)."""


class ConfigError(TTRobotError):
    """A config file or value is wrong: the message names the key, the value and what is allowed."""


class ModelError(TTRobotError):
    """A model file is missing, damaged, or was made for another config."""


class DataError(TTRobotError):
    """A dataset file is missing, damaged, or lacks the columns a command needs."""


class InputError(TTRobotError):
    """An argument to a public function is outside what it accepts (e.g. a landing target off the table)."""


class WorkerError(TTRobotError):
    """A worker process of a parallel run died (killed, out of memory, crashed)."""
