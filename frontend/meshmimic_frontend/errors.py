"""The one exception type the front end raises for problems a user can fix."""


class FrontendError(Exception):
    """A problem with the input, the environment, or a model's output.

    The message always says which file / option / key is concerned, what was
    expected and what was found; the command line prints it without a traceback.
    """
