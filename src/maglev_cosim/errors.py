"""The package's exceptions: one base, a few kinds (standard library only; bundled).

Every error names what it is about (component, variable, value).  `UserError`
marks input the user can fix (a command line, a scenario file, an SSP, a
parameter): the command line reports it in one line and exits with status 2.
"""

from __future__ import annotations


class MaglevError(Exception):
    """Base of every error this package raises on purpose."""


class UserError(MaglevError):
    """Input that cannot be used as given: the message says what and what would do."""


class ParameterError(UserError, ValueError):
    """A value that a block cannot take: names the block, the variable and the value."""

    def __init__(self, block: str, name: str, value: object, why: str) -> None:
        self.block, self.name, self.value = block, name, value
        super().__init__(f"{block}: {name} {why}" if why.startswith("=")
                         else f"{block}: {name} = {value!r} {why}")


class ModelError(MaglevError, RuntimeError):
    """A run-time failure of a model: names the block, the variable and the value."""


class SspError(UserError):
    """A system description that cannot be run: names the element and the value."""


class SettingsError(UserError):
    """Run settings (stop time, steps, output interval, overrides) that cannot be used."""


class FmuError(MaglevError):
    """An FMU refused a call or a value: names the instance, the variable and the value.
    `status` is the FMI status the FMU returned, where there was one."""

    def __init__(self, message: str, status: int | None = None) -> None:
        super().__init__(message)
        self.status = status


class CosimError(MaglevError):
    """A system that cannot be set up or failed while running."""


class BuildError(MaglevError):
    """The FMUs cannot be built here: says what is missing."""
