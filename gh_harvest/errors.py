"""Errors a user can fix: the command line prints their message as one line and exits with status 2."""


class UserError(Exception):
    """Bad input (a file, an option, a model): the message says what is wrong and what to do."""
