"""The one error type of `lfd`: bad input, named by field and rule."""


class LfdInputError(ValueError):
    """Invalid data, parameters or files; the message names the field and the rule it broke."""
