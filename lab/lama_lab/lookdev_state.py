"""What made a turntable frame, and whether what is on disk may be reused (no bpy).

Every frame file carries, in its header (``lama:key``), the fingerprint of everything that changes
its pixels: the material (its spec, or the .blend it came from, and the add-on's sources), the
stage (the lab's stage code, the HDRI file, the asset .blend and object, the camera), the render
settings, the engine, the device and Blender's version, the spin and the frame number. A resumed
run reuses a frame only if every file it needs (PNG; EXR with ``--exr``; the passes EXR with
``--passes``) is there, complete, readable, the right size, and carries the expected key.

The MP4, the contact sheet and the sidecar are made from the frames by the *finishing* step. Its
key is a digest of the frames' bytes and of what the finishing outputs show, so they are rebuilt
whenever any frame changed. It runs under a lock file (:class:`FinishLock`) so that of several
chunk tasks finishing at once exactly one builds them; on a farm a separate finishing step
(``--finish-only``) does it instead.
"""

import errno
import hashlib
import json
import os
import socket
import time
import uuid

from . import images

SIDECAR_VERSION = 1
HERE = os.path.dirname(os.path.abspath(__file__))


# -- digests ---------------------------------------------------------------------------------------------------


def digest(obj):
    """sha256 (hex) of ``obj`` as canonical JSON."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
                          .encode("utf-8")).hexdigest()


_FILE_HASHES = {}


def sha256_file(path):
    """sha256 (hex) of a file's bytes, cached by (path, size, mtime) within a process."""
    st = os.stat(path)
    key = (os.path.abspath(path), st.st_size, st.st_mtime_ns)
    if key not in _FILE_HASHES:
        h = hashlib.sha256()
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
        _FILE_HASHES[key] = h.hexdigest()
    return _FILE_HASHES[key]


def tree_digest(folder, suffixes):
    """sha256 over the files under ``folder`` ending in ``suffixes`` (relative names and bytes)."""
    h = hashlib.sha256()
    for root, dirs, files in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__" and not d.startswith("."))
        for name in sorted(files):
            if name.endswith(suffixes):
                path = os.path.join(root, name)
                h.update(os.path.relpath(path, folder).replace(os.sep, "/").encode())
                h.update(sha256_file(path).encode())
    return h.hexdigest()


def addon_digest():
    """Digest of the add-on's sources (Python, OSL, manifest): a change to the add-on re-renders frames."""
    import lama_layers

    return tree_digest(os.path.dirname(os.path.abspath(lama_layers.__file__)), (".py", ".osl", ".h", ".toml"))


def stage_digest():
    """Digest of the stage's code (a change to the stage re-renders frames)."""
    return digest({name: sha256_file(os.path.join(HERE, name)) for name in ("lookdev_stage.py", "render.py")})


def spec_material(spec):
    """The identity of a material built from a spec."""
    from lama_layers.core import specs

    return {"spec": specs.spec_to_dict(spec), "addon": addon_digest()}


def blend_material(path, name):
    """The identity of a material appended from a .blend: the file's bytes and the material's name."""
    return {"blend_sha256": sha256_file(path), "material": name, "addon": addon_digest()}


def render_identity(settings, engine_info, blender_version):
    """Everything besides the material that changes a frame's pixels."""
    w, h = settings.resolution
    ident = {"stage": stage_digest(), "resolution": [w, h], "samples": settings.samples,
             "bounces": settings.bounces, "seed": settings.seed, "clamp_indirect": settings.clamp_indirect,
             "frames": settings.frames, "engine": settings.engine, "device": engine_info["device_kind"],
             "implementation": engine_info["implementation"], "blender": blender_version,
             "passes": bool(settings.passes), "camera": settings.camera.describe()}
    if settings.hdri:
        ident["hdri"] = {"sha256": sha256_file(settings.hdri), "rotation": settings.hdri_rotation,
                         "strength": settings.hdri_strength}
    if settings.scene_blend and (settings.object_name or settings.camera.name):
        ident["scene_blend_sha256"] = sha256_file(settings.scene_blend)
        ident["object"] = settings.object_name
    return ident


def frame_key(material_identity, render_ident, spin, frame):
    return digest({"material": material_identity, "render": render_ident, "spin": spin, "frame": frame})


def frame_record(seconds, engine_info):
    """What a frame's header says about how it was rendered (not part of the key)."""
    return json.dumps({"seconds": round(seconds, 3), "device": engine_info["device"],
                       "engine": engine_info["engine"], "implementation": engine_info["implementation"],
                       "host": socket.gethostname(), "rendered_at": time.strftime("%Y-%m-%dT%H:%M:%S%z")},
                      ensure_ascii=False)


# -- resume decisions ----------------------------------------------------------------------------------------------


def frame_files(paths, frame, settings):
    """[(path, layers)] of the files a frame needs."""
    files = [(paths.png(frame), None)]
    if settings.exr:
        files.append((paths.exr(frame), None))
    if settings.passes:
        from .lookdev_plan import EXR_LAYERS

        files.append((paths.passes_exr(frame), EXR_LAYERS))
    return files


def check_frame(paths, frame, settings, key, verify=images.verify):
    """(ok, why not): whether the frame on disk may be reused.

    ``key`` is the expected key, or a tuple of keys any of which is accepted (a finishing task
    that does not know which device the chunks rendered on).

    Reasons: ``missing``, ``unreadable (...)`` (truncated, 0 bytes, not an image), ``wrong size``
    and ``stale`` (made with other settings or another material). ``verify`` reads a file
    completely and returns its header metadata (``images.verify``; tests pass a fake).
    """
    for path, layers in frame_files(paths, frame, settings):
        if not os.path.isfile(path):
            return False, f"missing {os.path.basename(path)}"
        try:
            meta = verify(path, settings.resolution, layers)
        except images.ImageSizeError:
            return False, f"wrong size {os.path.basename(path)}"
        except OSError:
            return False, f"unreadable {os.path.basename(path)}"
        if meta.get("key") not in (key if isinstance(key, tuple) else (key,)):
            return False, f"stale {os.path.basename(path)} (made with other settings or another material)"
    return True, ""


def plan_frames(paths, frames, settings, key_of, verify=images.verify):
    """{frame: reason} for the frames of ``frames`` that must be rendered (all of them with overwrite)."""
    todo = {}
    for frame in frames:
        if settings.overwrite:
            todo[frame] = "overwrite"
            continue
        ok, why = check_frame(paths, frame, settings, key_of(frame), verify)
        if not ok:
            todo[frame] = why
    return todo


def finish_key(frame_hashes, what):
    """Key of the finishing outputs: the frames' bytes and what the MP4 / sheet show (``what``)."""
    return digest({"frames": frame_hashes, "what": what})


# -- files written atomically ------------------------------------------------------------------------------------------


class OutputError(OSError):
    """An output (sidecar, MP4) could not be written completely."""


def write_json(path, obj):
    """Write JSON atomically: a unique temporary name, flushed and synced, read back, then renamed."""
    text = json.dumps(obj, indent=2, ensure_ascii=False, sort_keys=False) + "\n"
    data = text.encode("utf-8")
    tmp = images.temp_name(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        with open(tmp, "rb") as fh:
            if fh.read() != data:
                raise OutputError(f"{path}: what was read back differs from what was written")
        os.replace(tmp, path)
    except OSError as e:
        if os.path.exists(tmp):
            os.remove(tmp)
        if isinstance(e, OutputError):
            raise
        if e.errno == errno.ENOSPC:
            raise OutputError(errno.ENOSPC, f"{path}: no space left on the disk") from None
        raise OutputError(f"{path}: cannot write ({e.strerror or e})") from None
    return path


def read_json(path):
    """A JSON file's content, or None if it is missing or unreadable."""
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None


class FinishLock:
    """An exclusive lock on ``path`` held while finishing (a blocking ``flock``; freed if the process dies).

    Works between processes on one machine and on file systems with working POSIX locks; on a
    farm whose shared storage has none, use the job's separate finishing step (``--finish-only``).
    """

    def __init__(self, path):
        self.path = path
        self.fh = None

    def __enter__(self):
        os.makedirs(os.path.dirname(os.path.abspath(self.path)), exist_ok=True)
        self.fh = open(self.path, "a+b")
        try:
            import fcntl

            fcntl.flock(self.fh.fileno(), fcntl.LOCK_EX)
        except ImportError:  # Windows
            import msvcrt

            self.fh.seek(0)
            while True:
                try:
                    msvcrt.locking(self.fh.fileno(), msvcrt.LK_LOCK, 1)
                    break
                except OSError:
                    time.sleep(0.5)
        return self

    def __exit__(self, *exc):
        try:
            import fcntl

            fcntl.flock(self.fh.fileno(), fcntl.LOCK_UN)
        except ImportError:
            import msvcrt

            self.fh.seek(0)
            msvcrt.locking(self.fh.fileno(), msvcrt.LK_UNLCK, 1)
        self.fh.close()
        return False


def unique_suffix():
    return f"{os.getpid()}.{uuid.uuid4().hex[:8]}"
