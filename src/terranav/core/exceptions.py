"""Errors raised by terranav. Every input error names the file, the line/row and the field."""

from __future__ import annotations


class TerranavError(Exception):
    """Base class of all terranav errors."""


class InputError(TerranavError, ValueError):
    """Bad input data: names the source (file), the line or row (1-based) and the field.

    Parameters
    ----------
    message : str
        What is wrong, in words a user understands.
    source : str, optional
        File name or stream name the data came from.
    line : int, optional
        1-based line (text files) or row number.
    field : str, optional
        Column or field name.
    """

    def __init__(self, message: str, source: str | None = None, line: int | None = None,
                 field: str | None = None):
        self.message = message
        self.source = source
        self.line = line
        self.field = field
        super().__init__(self.__str__())

    def __str__(self) -> str:
        where = []
        if self.source:
            where.append(str(self.source))
        if self.line is not None:
            where.append(f"line {self.line}")
        if self.field:
            where.append(f"field '{self.field}'")
        return (": ".join([", ".join(where), self.message]) if where else self.message)


class ConfigError(TerranavError, ValueError):
    """Invalid configuration: names the key and what is expected."""

