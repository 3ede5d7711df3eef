"""The one exception type a user is meant to see."""


class SpineStudyError(Exception):
    """A problem the user can fix: bad input, a missing package, an unwritable path.

    The CLI prints its message as one line and exits non-zero; any other
    exception is a bug and is reported as such.
    """
