"""``scripts/comparison_set.py`` fails clearly and leaves nothing behind (issue 11): every bad option is one
line on stderr and exit 2 (no traceback, nothing rendered), a missing flip-evaluator degrades to no FLIP
column, and the scratch folder is removed on exit, on SIGTERM (at once, also mid-render) and after SIGKILL."""

import os
import signal
import subprocess
import sys
import time

import pytest

from lama_lab import comparison as cmp
from lama_lab import comparison_scratch as scratch

from .helpers import import_script

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(REPO, "scripts", "comparison_set.py")


@pytest.fixture(scope="module")
def cli():
    return import_script("comparison_set")


# (arguments, what the one line must say). {file} is an existing file, {tmp} a writable folder.
BAD = [
    (["--out", "{file}"], "--out {file}: is a file, not a folder"),
    (["--out", "{file}/sub"], "cannot write there"),
    (["--out", "/proc/lama_comparison_out"], "cannot write there"),
    (["--cache-dir", "{file}"], "--cache-dir {file}: is a file"),
    (["--cases-per-set", "0"], "must be at least 1"),
    (["--cases-per-set", "-1"], "must be at least 1"),
    (["--cases-per-set", "two"], "a whole number or 'all'"),
    (["--trade-cases-per-set", "0"], "must be at least 1"),
    (["--sets", ""], "--sets is empty"),
    (["--sets", ","], "--sets is empty"),
    (["--sets", "ior,nope"], "unknown set 'nope'"),
    (["--modes", ""], "--modes is empty"),
    (["--modes", "fresnel"], "unknown mode 'FRESNEL'"),
    (["--backend", ""], "--backend is empty"),
    (["--backend", "cuda"], "unknown backend 'cuda'"),
    (["--backend", "osl,osl"], "listed twice"),
    (["--quality", "best"], "invalid choice: 'best'"),
    (["--samples", "0"], "samples 0 is out of range"),
    (["--samples", "-3"], "samples -3 is out of range"),
    (["--samples", "lots"], "expected a whole number"),
    (["--samples", str(2 ** 40)], "is out of range (1 to 16777216)"),
    (["--truth-samples", "0"], "truth samples 0 is out of range"),
    (["--eevee-samples", "0"], "EEVEE samples 0 is out of range"),
    (["--resolution", "4"], "resolution 4 is out of range"),
    (["--resolution", "100000"], "resolution 100000 is out of range"),
    (["--step", "render"], "invalid choice: 'render'"),
    (["--chunk", "1/2"], "--chunk needs --step truth or --step modes"),
    (["--step", "truth", "--chunk", "3/2"], "--chunk '3/2': need 1 <= I <= N"),
    (["--step", "modes", "--chunk", "half"], "expected I/N"),
    (["--step", "modes", "--no-cache"], "drop --no-cache"),
    (["--truth-only", "--step", "merge"], "--truth-only contradicts --step merge"),
    (["--only", "ior_9.00"], "--only 'ior_9.00' is not a case of this run"),
    (["--ci", "--only", "ior_1.50"], "is not a case of this run"),  # --ci keeps the first case of each set
    (["--only"], "expected at least one argument"),
    (["--trade-samples", "16,x"], "comma-separated whole numbers"),
    (["--trade-samples", "512"], "trade samples: 512 is out of range (1 to 256)"),
    (["--truth-trade-samples", "0"], "truth trade samples: 0 is out of range"),
    (["--prune-cache", "--sets", "ior"], "--prune-cache needs"),
    (["--prune-cache", "--no-cache"], "--prune-cache needs"),
    (["--prune-cache", "--step", "modes"], "--prune-cache needs"),
    (["--frobnicate"], "unrecognized arguments: --frobnicate"),
]


@pytest.mark.unit
@pytest.mark.parametrize("argv,message", BAD, ids=[" ".join(a) or "empty" for a, _ in BAD])
def test_01_bad_arguments_are_one_line_and_exit_2(cli, tmp_path, capsys, argv, message):
    f = tmp_path / "a_file"
    f.write_text("x")
    fill = {"file": str(f), "tmp": str(tmp_path)}
    argv = [a.format(**fill) for a in argv]
    if not any(a == "--out" for a in argv):
        argv += ["--out", str(tmp_path / "out")]
    if not any(a == "--cache-dir" for a in argv):
        argv += ["--cache-dir", str(tmp_path / "cache")]
    with pytest.raises(SystemExit) as e:
        cli.parse_args(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("comparison_set.py: error: "), err
    assert message.format(**fill) in err, err
    assert "Traceback" not in err


@pytest.mark.unit
def test_02_every_option_has_a_bad_value_in_the_table(cli):
    """New options join the table: each option of the parser is tried with a bad value above."""
    tried = {a for argv, _ in BAD for a in argv if a.startswith("--")}
    parser_options = set()
    import argparse

    real = argparse.ArgumentParser.parse_args

    def capture(self, args=None, namespace=None):
        parser_options.update(o for a in self._actions for o in a.option_strings if o.startswith("--"))
        raise SystemExit(0)

    argparse.ArgumentParser.parse_args = capture
    try:
        with pytest.raises(SystemExit):
            cli.parse_args([])
    finally:
        argparse.ArgumentParser.parse_args = real
    # Flags that take no value have no bad value; they are tried in combination above or below.
    flags = {"--help", "--ci", "--no-trade", "--no-committed-cache", "--write-stage", "--no-cache", "--truth-only",
             "--prune-cache"}
    assert parser_options - flags <= tried, sorted(parser_options - flags - tried)


@pytest.mark.unit
@pytest.mark.parametrize("argv,message", [
    (["--cases-per-set", "0"], "must be at least 1"),  # was a traceback
    (["--cases-per-set", "-1"], "must be at least 1"),  # silently dropped a case
    (["--sets", ""], "--sets is empty"),  # was exit 0, nothing rendered
    (["--out", "{file}"], "is a file"),
])
def test_03_a_real_process_says_it_in_one_line_before_importing_blender(tmp_path, argv, message):
    f = tmp_path / "a_file"
    f.write_text("x")
    argv = [a.format(file=f) for a in argv]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "out")]
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, SCRIPT, *argv, "--cache-dir", str(tmp_path / "c")],
                          capture_output=True, text=True, timeout=60, cwd=REPO)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stderr.count("\n") == 1 and message in proc.stderr and "Traceback" not in proc.stderr
    assert proc.stdout == ""
    assert time.perf_counter() - start < 20  # refused before loading Blender and rendering anything


@pytest.mark.unit
def test_04_sweep_removes_the_scratch_of_dead_processes_only(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    pid = int(dead.stdout)
    gone = tmp_path / f"{scratch.SCRATCH_PREFIX}{pid}_abc"
    mine = tmp_path / f"{scratch.SCRATCH_PREFIX}{os.getpid()}_def"
    other = tmp_path / f"{scratch.SCRATCH_PREFIX}xyz"  # not a name this code makes: left alone
    for d in (gone, mine, other):
        d.mkdir()
        (d / "f.exr").write_bytes(b"x")
    assert scratch.sweep_scratch(str(tmp_path)) == [str(gone)]
    assert not gone.exists() and mine.exists() and other.exists()


def _scratch_folders(tmp):
    return sorted(p for p in os.listdir(tmp) if p.startswith(scratch.SCRATCH_PREFIX))


@pytest.mark.render
def test_05_sigterm_mid_render_removes_the_scratch_folder_at_once(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = dict(os.environ, TMPDIR=str(tmp))
    # The first truth render takes minutes (24^2 px, 2M spp): the signal arrives while Blender renders it.
    # The scratch folder is made just before that render.
    cmd = [sys.executable, SCRIPT, "--ci", "--sets", "ior", "--modes", "ROUGH_COATING", "--backend", "osl",
           "--truth-samples", "2000000", "--out", str(tmp_path / "out"), "--cache-dir", str(tmp_path / "cache"),
           "--no-committed-cache", "--no-trade", "--step", "truth"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=REPO)
    try:
        deadline = time.monotonic() + 120
        while not _scratch_folders(tmp):
            assert time.monotonic() < deadline and proc.poll() is None, "the run never started rendering"
            time.sleep(0.2)
        time.sleep(3.0)  # inside the first truth render
        assert proc.poll() is None
        sent = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=60)
        waited = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, out[-2000:]
    assert "stopped by signal SIGTERM" in out
    assert waited < 10, waited  # not after the render
    assert _scratch_folders(tmp) == []
    assert not (tmp_path / "cache").exists() or not os.listdir(tmp_path / "cache")  # nothing half-made cached


@pytest.mark.bpy
def test_06_without_flip_evaluator_the_run_completes_without_a_flip_column(blender, tmp_path, monkeypatch, capsys):
    """Before: every record, the truth included, failed with ModuleNotFoundError after the renders."""
    from lama_lab import comparison_run as run
    from lama_lab import metrics

    monkeypatch.setitem(sys.modules, "flip_evaluator", None)  # import fails as if not installed
    assert not metrics.flip_available()
    settings = cmp.Settings(resolution=16, samples=2, truth_samples=2, sets=("bumpy_base",), modes=("ROUGH_COATING",))
    lines = []
    result = run.run(str(tmp_path / "out"), settings, cache_dir=str(tmp_path / "cache"), log=lines.append)
    assert result.ok, result.failures
    assert any("flip-evaluator is not installed" in line and "pip install flip-evaluator" in line for line in lines)
    rec = next(r for r in result.records if r["mode"] == "ROUGH_COATING")
    assert "flip" not in rec and rec["rmse_down4"] > 0 and "noise_floor_flip" not in rec
    report = (tmp_path / "out" / "report.md").read_text()
    assert "flip-evaluator is not installed" in report
