"""Errors with a message a user can act on; the web layer maps each to a 4xx status."""


class StudyError(Exception):
    """Base of the errors a request can cause; ``status`` is the HTTP status to answer."""

    status = 400

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class NotFound(StudyError):
    """The thing asked for does not exist (or is not this participant's)."""

    status = 404


class Conflict(StudyError):
    """The request is valid but not now (already answered, wrong phase...)."""

    status = 409


class Invalid(StudyError):
    """The request's values are out of range or malformed."""

    status = 422


class Forbidden(StudyError):
    """The caller may not do this."""

    status = 403
