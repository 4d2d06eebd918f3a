"""The comparison run's scratch folder, and a clean exit on SIGTERM (bpy-free).

Scratch renders (masks, 1-sample timings, trade points, truths before they are
cached) go to one folder per process, ``lama_comparison_<pid>_*`` in the
system's temporary folder. It is removed at the run's end, at interpreter exit,
and at once on SIGTERM/SIGHUP once :func:`exit_on_signals` is installed; folders
a killed process (SIGKILL) left behind are removed by the next run on the
machine (:func:`sweep_scratch`).
"""

import atexit
import os
import re
import shutil
import signal
import sys
import tempfile
import threading

SCRATCH_PREFIX = "lama_comparison_"
_SCRATCH = None
_SCRATCH_NAME = re.compile(re.escape(SCRATCH_PREFIX) + r"(\d+)_")


def scratch_dir():
    """This process's scratch folder (the module docstring), made on first use."""
    global _SCRATCH
    if _SCRATCH is None:
        sweep_scratch()
        _SCRATCH = tempfile.mkdtemp(prefix=f"{SCRATCH_PREFIX}{os.getpid()}_")
    return _SCRATCH


def remove_scratch():
    global _SCRATCH
    if _SCRATCH is not None:
        shutil.rmtree(_SCRATCH, ignore_errors=True)
        _SCRATCH = None


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    return True


def sweep_scratch(folder=None):
    """Remove scratch folders of processes that no longer run (this user's); return their paths."""
    folder = folder or tempfile.gettempdir()
    removed = []
    try:
        names = os.listdir(folder)
    except OSError:
        return removed
    for name in names:
        m = _SCRATCH_NAME.match(name)
        path = os.path.join(folder, name)
        if m and not _alive(int(m.group(1))) and os.path.isdir(path) and os.stat(path).st_uid == os.getuid():
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
    return removed


atexit.register(remove_scratch)


def exit_on_signals(signals=(signal.SIGTERM, signal.SIGHUP), log=None):
    """On any of ``signals`` remove the scratch folder and exit with 128 + the signal, at once.

    A Python signal handler runs only when the main thread is back in Python -- after the render
    in progress, which may take minutes. So the signals are blocked in this thread (and in every
    thread started from it later: Blender's) and a watcher thread waits for them: Blender renders
    with the GIL released, so the watcher runs during a render. Call from the main thread *before
    importing bpy* (a thread that does not block them would take the default action: exit with no
    clean-up). Outputs are written atomically, so exiting mid-render leaves no partial result.
    """
    signal.pthread_sigmask(signal.SIG_BLOCK, signals)

    def watch():
        sig = signal.sigwait(signals)
        remove_scratch()
        if log:
            log(f"stopped by signal {signal.Signals(sig).name}: scratch folder removed")
        sys.stdout.flush()
        os._exit(128 + sig)

    threading.Thread(target=watch, name="lama-signal-watcher", daemon=True).start()
