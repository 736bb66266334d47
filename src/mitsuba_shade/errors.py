"""The user-facing exceptions of the library, and how a library message names an option.

:class:`InputError` is every error a user can fix (a file, a value, a path);
``mitsuba-shade`` prints it as one line and exits with status 2.

:class:`OptionError` is an :class:`InputError` about an option of a library
call. It names the option by its keyword argument (``defines``, ``force``,
``keys``, ``learning_rate`` ...), never by a command-line flag, because a
library function is called from Python too, and several commands expose one
parameter under different flags. Its message is ``"OPTION: DETAIL"`` (or
``DETAIL`` alone when the error is about no single option); other options the
detail mentions are written ``{name}`` in it and listed in ``mentions``.

The command line turns the names into flags: ``mitsuba-shade`` maps an
``OptionError`` out of any command through the command's own options
(each argparse ``dest`` -> its longest option string) plus the command's ``FLAGS`` for names that differ
(``mitsuba_shade.commands``). Code that wants the same mapping elsewhere
wraps its calls in :func:`flag_names`.
"""

from __future__ import annotations

from contextlib import contextmanager


class InputError(ValueError):
    """A user-supplied file, value or path cannot be used; the message says why."""


class OptionError(InputError):
    """An option of a library call is refused.

    Parameters
    ----------
    option : str or None
        The keyword argument's name; ``None`` when the detail is the whole message (it then names
        its options only through ``mentions``).
    detail : str
        Why, and what is allowed; ``{name}`` stands for the option ``name`` of ``mentions``.
    mentions : tuple of str, or dict name -> str
        The options written ``{name}`` in ``detail``. A dict gives how the library writes each one
        (``{"force": "force=True"}``); a name alone is written as it is.

    ``str(error)`` is :meth:`text` without flags: ``"OPTION: DETAIL"`` in the library's words.
    """

    def __init__(self, option: str | None, detail: str, mentions=()):
        self.option, self.detail = option, detail
        self.mentions = dict(mentions) if isinstance(mentions, dict) else {name: name for name in mentions}
        super().__init__(self.text({}))

    def text(self, flags: dict) -> str:
        """The message with ``option`` and each mention written as ``flags`` names them.

        ``flags``: option name -> flag; a name missing from it is written in the library's words.
        """
        detail = self.detail
        for name, own in self.mentions.items():
            detail = detail.replace("{" + name + "}", flags.get(name, own))
        return detail if self.option is None else f"{flags.get(self.option, self.option)}: {detail}"


@contextmanager
def flag_names(flags: dict):
    """Re-raise an :class:`OptionError` of the block as an :class:`InputError` that names the flags.

    ``flags``: option name -> flag, see :meth:`OptionError.text`.
    """
    try:
        yield
    except OptionError as exc:
        raise InputError(exc.text(flags)) from None
