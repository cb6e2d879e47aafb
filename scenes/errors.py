"""The one error type for bad input: it names the field and what is allowed."""


class InputError(ValueError):
    """Bad user input. `str()` is a single line: '<field>: <what is wrong and the fix>'."""

    def __init__(self, field: str, message: str):
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")
