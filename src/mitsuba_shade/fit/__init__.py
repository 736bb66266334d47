r"""Fitting an analytic model (any plugin whose declaration has fittable parameters) to any BSDF by Dr.Jit's autodiff.

The target is any BSDF Mitsuba can load (a plugin of this package, a
built-in, a measured MERL table through the ``merl`` plugin). It is evaluated
once on a fixed set of direction pairs; the model's parameters are then
moved, through the model plugin's own ``eval`` and Dr.Jit's automatic
differentiation, to minimise a metric. The package is split by job:

:mod:`~mitsuba_shade.fit.grid`
    the direction pairs (a Rusinkiewicz half/difference grid with its
    ``dwi dwo`` measure) and the metrics ``ngan``, ``l2``, ``log``;
:mod:`~mitsuba_shade.fit.parameters`
    which models can be fitted, their parameters, settings and ranges, all
    read from the plugins' declarations (``declaration(model).fittable(...)``
    with each parameter's declared ``Fit`` latent mapping);
:mod:`~mitsuba_shade.fit.latents`
    the maps between unconstrained latents and parameter values;
:mod:`~mitsuba_shade.fit.optimizers`
    Levenberg-Marquardt (forward-mode Jacobians, the default) and Adam
    (reverse-mode gradients);
:mod:`~mitsuba_shade.fit.problem`
    one fit (:func:`fit`, :func:`prepare`) and its :class:`FitResult`;
:mod:`~mitsuba_shade.fit.report`
    the report files of a fit and the table of many;
:mod:`~mitsuba_shade.fit.jobs`
    the targets of a command line and :func:`fit_many` (in-process, local
    processes or a Dask cluster);
:mod:`~mitsuba_shade.fit.options`
    :class:`OptionError`: a bad option is refused naming the keyword
    argument (``init``, ``fix``...); a command maps it to its flag with
    :func:`flag_names`.

Everything public is re-exported here: ``from mitsuba_shade import fit;
fit.fit(target, "ward")``.
"""

from mitsuba_shade.fit.grid import DEFAULT_METRIC, GRID, MAX_THETA_DEG, METRICS, Directions, directions, metric_values
from mitsuba_shade.fit.jobs import Target, expand_targets, fit_job, fit_many, is_interrupt, report_name, result_from_json
from mitsuba_shade.fit.latents import (F0_MAX, LATENT_BOUND, conductor_from_reflectivity, from_latent,
                                       reflectivity_from_conductor, to_latent)
from mitsuba_shade.fit.optimizers import (DEFAULT_ITERATIONS, DEFAULT_ITERATIONS_BY_OPTIMIZER, DEFAULT_LEARNING_RATE,
                                          DEFAULT_OPTIMIZER, LAMBDA_MAX, LAMBDA_MIN, LAMBDA_START, MAX_ITERATIONS,
                                          OPTIMIZERS, RELATIVE_TOLERANCE, adam, check_iterations, check_optimizer,
                                          levenberg_marquardt)
from mitsuba_shade.errors import OptionError, flag_names
from mitsuba_shade.fit.options import parse_assignments, parse_names
from mitsuba_shade.fit.parameters import (MODEL_SETTINGS, MODELS, Parameter, arrange, check_options, fit_bounds,
                                          fittable_models, model_label, model_parameters, parse_model, settings_of)
from mitsuba_shade.fit.problem import (SUCCESS_THRESHOLD, FitProblem, FitResult, check_threshold, check_variant,
                                       conductor_f0, fit, fitted_bsdf, format_value, load_model, load_target,
                                       model_spec, prepare, xml_snippet)
from mitsuba_shade.fit.report import (REPORT_THETAS, REPORT_VIEWS, check_report_outputs, format_table, report_paths,
                                      write_report)

__all__ = [
    "DEFAULT_ITERATIONS", "DEFAULT_ITERATIONS_BY_OPTIMIZER", "DEFAULT_LEARNING_RATE", "DEFAULT_METRIC",
    "DEFAULT_OPTIMIZER", "Directions", "F0_MAX", "FitProblem", "FitResult", "GRID", "LAMBDA_MAX", "LAMBDA_MIN",
    "LAMBDA_START", "LATENT_BOUND", "MAX_ITERATIONS", "MAX_THETA_DEG", "METRICS", "MODELS", "MODEL_SETTINGS",
    "OPTIMIZERS", "OptionError", "Parameter", "RELATIVE_TOLERANCE", "REPORT_THETAS", "REPORT_VIEWS",
    "SUCCESS_THRESHOLD", "Target", "adam", "arrange", "check_iterations", "check_optimizer", "check_options",
    "check_report_outputs", "check_threshold", "check_variant", "conductor_f0", "conductor_from_reflectivity",
    "directions", "expand_targets", "fit", "fit_bounds", "fit_job", "fit_many", "fittable_models", "fitted_bsdf",
    "flag_names", "format_table", "format_value", "from_latent", "is_interrupt", "levenberg_marquardt",
    "load_model", "load_target", "metric_values", "model_label", "model_parameters", "model_spec",
    "parse_assignments", "parse_model", "parse_names", "prepare", "reflectivity_from_conductor", "report_name",
    "report_paths", "result_from_json", "settings_of", "to_latent", "write_report", "xml_snippet",
]
