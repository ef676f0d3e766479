"""Errors of the clinic store. All are ValueErrors, so the CLI prints one line and exits 2."""


class ClinicError(ValueError):
    """Invalid input or a refused operation; the message names the field and the rule."""


class AccessDenied(ClinicError):
    """The caller's role or clinic does not allow this read or write."""


class AuthenticationFailed(ClinicError):
    """Unknown user, wrong password, or an expired or unknown token."""
