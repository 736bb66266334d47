"""The user-facing exceptions of the library, and how a library message names an option.

Every exception a user of the package may meet is defined here, and only here,
so that any module can import it without importing the module that raises it
(this module imports only the standard library: :mod:`mitsuba_shade.declaration`
is stdlib-only too). Each is also importable from the module that raises it
(``mitsuba_shade.merl.MERLFileError``, ``mitsuba_shade._params.ParameterError``
...), where it used to be defined.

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

#: The console script's name, as error messages and usage hints write it.
PROG = "mitsuba-shade"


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


class UsageError(Exception):
    """A command line that argparse rejected; ``main`` prints it as one line, exit status 2.

    ``prog`` is the parser that rejected it (``mitsuba-shade`` or ``mitsuba-shade COMMAND``);
    ``mitsuba_shade.commands._common.usage_hint`` adds where to read the usage.
    """

    def __init__(self, message: str, prog: str = PROG):
        super().__init__(message)
        self.message, self.prog = message, prog


# --- plugins and their declarations ---------------------------------------------

class ParameterError(ValueError):
    """A plugin parameter has a value the plugin does not allow (raised at load time)."""


class SpecError(ValueError):
    """A spec dictionary has a parameter its declaration does not allow.

    The message is ``"PLUGIN: parameter 'NAME' is VALUE; allowed: ..."``, the
    form of the plugins' load-time errors. ``plugin`` and ``parameter`` name
    them, so a command can map the parameter to its own flag.
    """

    def __init__(self, plugin: str, parameter: str, message: str):
        super().__init__(f"{plugin}: parameter '{parameter}' {message}")
        self.plugin, self.parameter = plugin, parameter


# --- files and scenes ----------------------------------------------------------

class MERLFileError(InputError):
    """A MERL file that cannot be used; the message names the file and the defect."""


class RGLFileError(InputError):
    """An RGL file that cannot be used; the message names the file, the field and the defect."""


class MeshError(ValueError):
    """A mesh file's defect (the message names the defect; the caller adds the file)."""


class SceneError(InputError):
    """The scene cannot be rasterized (unsupported shape, bad mesh, no lights); the message says how to fix it."""


# --- the environment and optional extras ---------------------------------------

class LLVMUnavailableError(RuntimeError):
    """The LLVM backend cannot be used safely; the message names the fix."""


class ToneError(ValueError):
    """A view transform that cannot be used (unknown view, OpenColorIO missing); the message says why."""


class DenoiseError(ValueError):
    """Denoising cannot run (pyoidn missing); the message says why."""


# --- checks and fits -----------------------------------------------------------

class BSDFCheckError(AssertionError):
    """A BSDF failed a check; ``report`` is the :class:`mitsuba_shade.testing.BSDFReport`."""

    def __init__(self, report):
        failed = ", ".join(f"{r.check} ({r.figure})" for r in report.failures())
        super().__init__(f"{report.label} failed {failed}\n{report.format_table()}")
        self.report = report


class RenderMismatchError(AssertionError):
    """A render differs from its reference beyond noise.

    Attributes: ``p_values`` (h, w, c) float64, ``mask`` (h, w) bool (pixels
    with a channel below the per-test level), ``failing`` and ``allowed``
    (pixel-channel counts), ``p_value`` (the Šidák-combined p-value),
    ``files`` (the pictures written, by kind, when an ``out`` folder was given).
    """

    def __init__(self, message, p_values, mask, failing, allowed, p_value, files=None):
        super().__init__(message)
        self.p_values, self.mask, self.failing, self.allowed, self.p_value = p_values, mask, failing, allowed, p_value
        self.files = files or {}


class FitInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped :func:`mitsuba_shade.fit_image.fit`; ``result`` (a ``FitResult``, ``interrupted``
    True) holds the best values so far, which the scene has been given. A ``KeyboardInterrupt``, so a
    caller that does not look for it still stops as Ctrl-C asks."""

    def __init__(self, result):
        super().__init__(f"fit interrupted after {len(result.losses)} iterations")
        self.result = result


@contextmanager
def flag_names(flags: dict):
    """Re-raise an :class:`OptionError` of the block as an :class:`InputError` that names the flags.

    ``flags``: option name -> flag, see :meth:`OptionError.text`.
    """
    try:
        yield
    except OptionError as exc:
        raise InputError(exc.text(flags)) from None
