"""What every command line of the lab shares (bpy-free): its arguments under Blender or Python, a
parser whose errors are one line, and durations as text."""

import argparse
import os
import tempfile
import time


def script_args(argv, script):
    """The arguments meant for ``script``, however it was started.

    ``blender -b -P script.py -- ARGS`` and ``python script.py [--] ARGS``: after ``--`` if
    present, else everything after the script; ``blender -b -P script.py`` alone has none (the
    rest are Blender's own).
    """
    if "--" in argv:
        return argv[argv.index("--") + 1:]
    if argv and os.path.abspath(argv[0]) == os.path.abspath(script):
        return argv[1:]
    return []


class Parser(argparse.ArgumentParser):
    """argparse with one line on stderr for any error (no usage dump), exit 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (--help lists the options)\n")

    def writable_folder(self, path, option):
        """Fail (exit 2) unless ``path`` is, or can be made, a folder this process can write in."""
        if os.path.exists(path) and not os.path.isdir(path):
            self.error(f"{option} {path}: is a file, not a folder")
        try:
            os.makedirs(path, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=path, prefix=".lama_write_test_"):
                pass
        except OSError as e:
            self.error(f"{option} {path}: cannot write there ({e.strerror or e})")


def hms(seconds):
    """Seconds as m:ss (or h:mm:ss)."""
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class Progress:
    """A progress line per finished job: elapsed time and a remaining estimate.

    ``jobs`` is a number of equal jobs, or a list of ``(kind, work)`` or ``(kind, work, calls)``:
    a job is estimated as calls x OVERHEAD + rate(kind) x work (for renders, work is samples x
    pixels and calls its render calls), each kind's rate the measured mean so far (a prior until
    the first of its kind finishes). Equal jobs are ``("job", 1, 0)``: the mean time per job.
    Jobs of zero work (a cached truth) cost nothing. Measured here (2 shared cores, Cycles OSL): a
    render call costs 1-2 s before its first sample (sync, OSL compile), a 64^2 truth sample
    0.013-0.035 s; EEVEE on a software OpenGL ~4 s per call and ~1 s per 64^2 sample.
    """

    OVERHEAD = 1.5
    PRIOR = {"truth": 0.035 / (64 * 64), "mode": 0.004 / (64 * 64), "eevee": 1.0 / (64 * 64)}

    def __init__(self, jobs, log=print, clock=time.perf_counter):
        if isinstance(jobs, int):
            jobs = [("job", 1, 0)] * jobs
        self.jobs = [tuple(j) + (1,) * (3 - len(j)) for j in jobs]  # (kind, work, calls)
        self.log = log
        self.clock = clock
        self.done = 0
        self.start = clock()
        self.spent = {}  # kind -> [seconds past overhead, work]

    def rate(self, kind):
        s, w = self.spent.get(kind, (0.0, 0.0))
        return s / w if w > 0 else self.PRIOR.get(kind, self.PRIOR["mode"])

    def remaining(self, start):
        """Estimated seconds of jobs[start:]."""
        return sum(c * self.OVERHEAD + self.rate(k) * w for k, w, c in self.jobs[start:] if w > 0)

    def record(self, index, total, counted=True):
        """Job ``index`` took ``total`` seconds; returns "elapsed ..., remaining ~..."."""
        kind, work, calls = self.jobs[index]
        if counted and total > 0 and work > 0:
            spent = self.spent.setdefault(kind, [0.0, 0.0])
            spent[0] += max(0.0, total - calls * self.OVERHEAD)
            spent[1] += work
        self.done += 1
        return f"elapsed {hms(self.clock() - self.start)}, remaining ~{hms(self.remaining(index + 1))}"

    def finish(self, index, seconds, label, counted=True, total=None):
        """Job ``index`` is done: log it. ``seconds`` is shown, ``total`` (default: ``seconds``) is what it took."""
        status = self.record(index, seconds if total is None else total, counted)
        self.log(f"[{self.done}/{len(self.jobs)}] {label}: {seconds:.1f} s   {status}")
