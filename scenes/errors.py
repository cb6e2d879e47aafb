"""The one error type for bad input: it names the field and what is allowed."""


class InputError(ValueError):
    """Bad user input. `str()` is a single line: '<field>: <what is wrong and the fix>'."""

    def __init__(self, field: str, message: str):
        # a user's key or value may hold a line break ('camera."\n"' in a TOML file): shown
        # escaped, so the message stays one line
        self.field, self.message = _one_line(str(field)), _one_line(str(message))
        super().__init__(f"{self.field}: {self.message}")


def _one_line(text: str) -> str:
    return text.replace("\r", "\\r").replace("\n", "\\n")
