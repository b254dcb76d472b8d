"""The one error type that the command line turns into a clear message and exit code 2."""

from __future__ import annotations


class SpacevalError(Exception):
    """Bad input or an unmet requirement, reported to the user without a traceback.

    ``where`` names the place of the problem (``file:line``, ``field``, ``column``), ``message`` says
    what is wrong and, where it helps, what was expected.
    """

    def __init__(self, message: str, where: str | None = None) -> None:
        self.message = message
        self.where = where
        super().__init__(self.__str__())

    def __str__(self) -> str:
        return f"{self.where}: {self.message}" if self.where else self.message


class SolverError(SpacevalError):
    """An optimiser did not return a usable solution; the message carries its status."""
