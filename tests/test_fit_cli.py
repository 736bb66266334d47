"""``mitsuba-shade fit``: the report, the table, many targets in workers or on Dask, and bad input."""

import json

import mitsuba as mi
import numpy as np
import pytest

import interrupting  # tests/interrupting.py
from mitsuba_shade import fit
from mitsuba_shade.cli import main

CU = "roughconductor:alpha=0.15,material=Cu"


def test_cli_fit_writes_the_report(tmp_path, capsys):
    """One target: the parameters, the error and the time printed; lobes figure, metrics, snippet, JSON written.

    Catches a report of the start instead of the fit, a snippet that Mitsuba cannot load, a lobe
    comparison of the wrong pair (its metric would not be ~0), and a --json that is not the result.
    """
    out, table = tmp_path / "report", tmp_path / "fits.json"
    assert main(["fit", CU, "--model", "cooktorrance", "--init", "alpha=0.6", "-o", str(out),
                 "--json", str(table)]) == 0
    printed = capsys.readouterr().out
    assert "alpha=0.15," in printed and "success" in printed and " s, " in printed and "F0 = (0.952" in printed
    paths = fit.report_paths(out, fit.report_name(CU))
    for path in paths.values():
        assert path.is_file(), path
    metrics = json.loads(paths["metrics"].read_text())["metrics"]
    assert all(v < 1e-4 for values in metrics.values() for v in values.values())
    snippet = paths["xml"].read_text()
    bsdf = mi.load_string(snippet.split("-->\n", 1)[1].replace("<bsdf ", '<bsdf version="3.0.0" ', 1))
    assert mi.traverse(bsdf)["alpha.value"][0] == pytest.approx(0.15, rel=1e-3)
    rows = json.loads(table.read_text())
    assert len(rows) == 1 and rows[0]["parameters"]["alpha"] == pytest.approx(0.15, rel=1e-3)
    assert rows[0]["success"] and rows[0]["seconds"] > 0


def test_cli_unmatched_target_exits_1_with_its_residual(capsys):
    """toon by phong: printed as NO FIT with its relative error, exit status 1 (a script can tell)."""
    assert main(["fit", "toon:reflectance=0.8", "--model", "phong"]) == 1
    printed = capsys.readouterr().out
    assert "NO FIT: relative error 0.1" in printed and "1 of 1 fits end above the relative error 0.05" in printed


def test_cli_threshold_changes_the_verdict(capsys):
    """--threshold is the line between fit and no fit: toon passes a loose 0.5, the same numbers otherwise."""
    assert main(["fit", "toon:reflectance=0.8", "--model", "phong", "--threshold", "0.5"]) == 0
    assert "success (relative error 0.1" in capsys.readouterr().out


def test_many_targets_in_local_workers_give_the_serial_results():
    """Two spawned processes: every target's result as in-process, in the targets' order.

    Catches results put back on the wrong target and a worker that fits with other options.
    """
    targets = fit.expand_targets([CU, "roughconductor:alpha=0.3,material=Au"])
    options = {"model": "cooktorrance", "iterations": 40}
    serial = fit.fit_many(targets, **options)
    parallel = fit.fit_many(targets, workers=2, **options)
    assert [r.target for r in parallel] == [t.text for t in targets]
    for a, b in zip(serial, parallel):
        assert a.parameters["alpha"] == pytest.approx(b.parameters["alpha"], rel=1e-5)
        np.testing.assert_allclose(a.f0, b.f0, rtol=1e-5)
    assert [round(r.parameters["alpha"], 4) for r in parallel] == [0.15, 0.3]
    table = fit.format_table(parallel)
    assert len(table.splitlines()) == 3 and "Au" in table.splitlines()[2]


def test_many_targets_on_a_dask_cluster(capsys):
    """--scheduler: the targets fit on a Dask LocalCluster (in-process workers: quick), one table.

    Catches a job that cannot be sent to a worker (not plain data) and a table missing a target.
    """
    distributed = pytest.importorskip("distributed", reason="pip install 'mitsuba-shade[cluster]'")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        status = main(["fit", CU, "diffuse:reflectance=0.4", "--model", "phong", "--iterations", "30",
                       "--scheduler", cluster.scheduler_address])
    printed = capsys.readouterr().out
    assert status == 1  # phong cannot match the conductor; the diffuse target fits
    lines = [line for line in printed.splitlines()  # the table's rows (the summaries have "->")
             if line.startswith((CU + " ", "diffuse:reflectance=0.4 ")) and " -> " not in line]
    assert len(lines) == 2 and "NO FIT" in lines[0] and "fit" in lines[1].split()


@pytest.fixture(scope="module")
def merl_folder(tmp_path_factory):
    """A folder with a good MERL table and, after it in sorted order, a truncated one."""
    import mitsuba_shade
    from mitsuba_shade import merl

    mitsuba_shade.set_variant("llvm_ad_rgb")
    folder = tmp_path_factory.mktemp("tables")
    merl.tabulate(mi.load_dict({"type": "diffuse"}), folder / "a_good.binary")
    (folder / "b_bad.binary").write_bytes(np.array([90, 90, 180], "<i4").tobytes() + bytes(100))
    return folder


@pytest.fixture
def empty_folder(tmp_path):
    folder = tmp_path / "empty"
    folder.mkdir()
    return folder


@pytest.mark.parametrize("argv,message", [
    (["fit", CU, "--init", "roughness=0.2"], "--init: unknown parameter 'roughness'; this model fits: alpha, eta, k"),
    (["fit", CU, "--model", "phong", "--fix", "alpha"],
     "--fix: unknown parameter 'alpha'; this model fits: exponent, diffuse_reflectance, specular_reflectance"),
    (["fit", CU, "--model", "roughconductor"], "--model: 'roughconductor' cannot be fitted; choose one of: "),
    (["fit", CU, "--model", "ward", "--init", "alpha=2"], "--init: alpha: [2.0]; allowed: values in (0.001, 1)"),
    # A setting the model plugin refuses: before the fix, an 'unexpected RuntimeError' with the plugin's
    # traceback and exit status 1, raised inside the first job.
    (["fit", CU, "--model", "phong:lobe=bad"], "--model: phong: lobe 'bad'; allowed: blinn, mirror"),
    (["fit", CU, "--model", "cooktorrance:fresnel=dielectric,int_ior=-1"], "parameter 'int_ior' is -1"),
    (["fit", CU, "--metric", "l1"], "invalid choice: 'l1'"),
    (["fit", CU, "--iterations", "-1"], "--iterations: must be from 0 to"),
    (["fit", CU, "--threshold", "0"], "--threshold must be positive"),
    # The library names its option (learning_rate); the command says which flag that is.
    (["fit", CU, "--optimizer", "adam", "--learning-rate", "20"], "--learning-rate: 20.0: a number in (0, 10]"),
    (["fit", CU, "--threshold", "nan"], "--threshold: must be a finite number"),
    (["fit", "{tmp}/missing.binary"], "MERL file '{tmp}/missing.binary' does not exist"),
    (["fit", "{empty}"], "holds no MERL .binary file"),
    # A bad file after a good one (sorted: a_good, b_bad): refused before the first fit starts.
    (["fit", "{merl_folder}", "--json", "{tmp}/out.json"], "b_bad.binary': truncated: 112 bytes"),
    (["fit", "nosuchtype:alpha=1"], "could not load BSDF 'nosuchtype:alpha=1'"),
    # Before the fix: fitted, and reported as NO FIT with a relative error of 1 (exit status 1). Now the
    # declared range of diffuse's reflectance refuses it before the target is evaluated.
    (["fit", "diffuse:reflectance=-1", "--model", "phong"], "parameter 'reflectance' is -1; allowed: finite values"),
    (["fit", CU, CU], "two targets share the report name"),
    (["fit", CU, "--variant", "scalar_rgb"], "needs a JIT variant"),
    (["fit", CU, "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "not allowed with argument"),
    (["fit", CU, "-o", "{file}"], "is a file; give a folder"),
    (["fit", CU, "--json", "{file}"], "exists; pass --force"),
    # Before the fix: every fit ran, the report wrote NAME.json, then --json failed on that file ("created by
    # another process") after all the work, and the results JSON was never written.
    (["fit", "diffuse", "--model", "phong", "-o", "{tmp}/r", "--json", "{tmp}/r/diffuse.json"],
     "--json '{tmp}/r/diffuse.json' is one of the report files that -o writes"),
])
def test_cli_bad_input_is_one_line(argv, message, tmp_path, empty_folder, merl_folder, capsys):
    """One line ``mitsuba-shade: error: ...`` naming what is allowed, exit status 2, nothing written."""
    existing = tmp_path / "existing.json"
    existing.write_text("keep")
    fill = {"tmp": str(tmp_path), "empty": str(empty_folder), "file": str(existing), "merl_folder": str(merl_folder)}
    argv = [a.format(**fill) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("mitsuba-shade: error: ") and err.count("\n") == 1, err
    assert message.format(**fill) in err
    assert existing.read_text() == "keep" and not (tmp_path / "out.json").exists()


def test_cli_existing_report_needs_force(tmp_path, capsys):
    """A second fit into the same -o folder is refused before any work; --force overwrites."""
    out = tmp_path / "r"
    assert main(["fit", "diffuse:reflectance=0.4", "--model", "phong", "--iterations", "5", "-o", str(out)]) == 0
    capsys.readouterr()
    assert main(["fit", "diffuse:reflectance=0.4", "--model", "phong", "--iterations", "5", "-o", str(out)]) == 2
    assert "exists (from an earlier fit); pass --force" in capsys.readouterr().err
    assert main(["fit", "diffuse:reflectance=0.4", "--model", "phong", "--iterations", "5", "-o", str(out),
                 "--force"]) == 0


def test_a_spec_target_that_does_not_load_stops_the_run_before_any_fit(monkeypatch):
    """A ``TYPE:name=value`` target Mitsuba refuses (``alpha=abc``) is refused before the first job runs.
    Before the fix it was loaded only inside its own job, so the fits listed before it ran and were thrown
    away (the job counter below was 1)."""
    from mitsuba_shade import fit
    from mitsuba_shade.io import InputError

    calls = []
    real_job = fit.fit_job
    monkeypatch.setattr(fit.jobs, "fit_job", lambda job: calls.append(job) or real_job(job))
    targets = fit.expand_targets(["diffuse:reflectance=0.4", "roughconductor:alpha=abc"])
    with pytest.raises(InputError, match="could not load BSDF 'roughconductor:alpha=abc'"):
        fit.fit_many(targets, model="phong", iterations=3)
    assert calls == []
    # Control: with a good target alone the job does run.
    fit.fit_many(fit.expand_targets(["diffuse:reflectance=0.4"]), model="phong", iterations=3)
    assert len(calls) == 1


#: A batch long enough that Ctrl-C after the first finished fit finds others not yet done.
BATCH = [f"roughconductor:alpha={0.1 + 0.025 * i:.3f},material=Cu" for i in range(12)]


# Catches: Ctrl-C in a batch throwing away the fits that had finished (the reports were written only
# after the last fit, --json never), and a local pool that, interrupted, still runs every queued fit
# before exiting. The command runs in its own process and gets a real SIGINT after its first report.
# Failed before the fix (no report line ever appeared before the end; nothing was kept).
@pytest.mark.parametrize("workers", [None, 2])
def test_ctrl_c_keeps_the_finished_fits_of_a_batch(tmp_path, workers):
    out, table = tmp_path / "report", tmp_path / "fits.json"
    args = ["fit", *BATCH, "--model", "cooktorrance", "-o", out, "--json", table]
    args += ["--workers", str(workers)] if workers else []
    status, printed, err = interrupting.interrupt_when(args, r"^wrote .*\.lobes\.png", cwd=tmp_path)
    assert status == 130, err
    assert "interrupted" in err and "Traceback" not in err
    rows = json.loads(table.read_text())
    assert 1 <= len(rows) < len(BATCH)
    kept = {row["target"] for row in rows}
    for text in BATCH:
        paths = fit.report_paths(out, fit.report_name(text)).values()
        assert all(p.is_file() for p in paths) if text in kept else not any(p.exists() for p in paths), text
    for row in rows:  # each kept fit is a finished one: its own alpha recovered
        assert row["parameters"]["alpha"] == pytest.approx(float(row["target"].split("alpha=")[1].split(",")[0]),
                                                           rel=1e-2)
