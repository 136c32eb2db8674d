"""A batch's jobs: a glob of models with the render flags every job takes, or a manifest (TOML `[[job]]` tables,
or JSON Lines for machines), each job one `vkd20 render` as its flags say; its output under the batch's folder;
its key (the job, its input files' contents, vkd20's version), which its sidecar keeps, so that a re-run
skips what is done.

    [defaults]                          # any render flag, for every job (the CLI's flags come first)
    size = "256x256"
    [[job]]
    model = "assets/duck.glb"           # or scene = "my-scene.toml"
    camera = "30,20,4"
    output = "duck/30.png"              # under the output folder; default: named after the model
    set = { "sampler.filter" = "nearest" }
"""

from __future__ import annotations

import glob
import hashlib
import json
import re
import tomllib
import urllib.parse
from dataclasses import dataclass
from pathlib import Path

from vkd20.errors import UserError, show

MODEL_SUFFIXES = (".glb", ".gltf", ".obj")
# the render flags a manifest's job may give, by their argparse names (vkd20/batch/flags.py::add_job_flags)
JOB_KEYS = ("scene", "turntable", "path", "fps", "up", "animate", "size", "samples", "camera", "effects", "view",
            "background", "environment")
MANIFEST_SUFFIXES = (".toml", ".jsonl", ".json")


@dataclass(frozen=True)
class Job:
    name: str                     # its output's path under the batch's folder, as the report names it
    argv: tuple[str, ...]         # the render flags of this job (the model first, where there is one)
    output: str                   # relative to the batch's folder
    model: str | None = None

    @property
    def animated(self) -> bool:
        return "--turntable" in self.argv or "--path" in self.argv


def glob_jobs(pattern: str, flags: list[str]) -> list[Job]:
    """One job per model the glob finds (`**` recursive), its output mirroring the model's path below the
    glob's fixed part: assets/**/*.glb finds assets/a/b.glb, written as DIR/a/b.png (.webp for a turntable)."""
    found = sorted(p for p in glob.glob(pattern, recursive=True) if Path(p).suffix.lower() in MODEL_SUFFIXES
                   and Path(p).is_file())
    if not found:
        raise UserError(f"{pattern}: no .glb, .gltf or .obj file matches")
    base = _fixed_part(pattern)
    animated = "--turntable" in flags or "--path" in flags
    jobs = []
    for p in found:
        rel = Path(p).relative_to(base) if Path(p).is_relative_to(base) else Path(Path(p).name)
        out = str(rel.with_suffix(".webp" if animated else ".png"))
        jobs.append(Job(out, (p, *flags), out, p))
    return _unique(jobs, pattern)


def _fixed_part(pattern: str) -> Path:
    """The folder a glob's matches lie under: its components before the first with a wildcard."""
    parts = []
    for part in Path(pattern).parts:
        if glob.has_magic(part):
            break
        parts.append(part)
    fixed = Path(*parts) if parts else Path(".")
    return fixed if fixed.is_dir() else fixed.parent


def manifest_jobs(path: Path, flags: list[str]) -> list[Job]:
    """The jobs of a TOML manifest ([defaults] and [[job]] tables) or a JSON Lines one (one object per line).
    Any error is the manifest's: UserError naming the file and the job."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read the manifest: {getattr(exc, 'strerror', None) or exc}") from None
    defaults: dict = {}
    if path.suffix.lower() == ".toml":
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise UserError(f"{path}: not TOML: {exc}") from None
        unknown = sorted(set(data) - {"defaults", "job"})
        if unknown:
            raise UserError(f"{path}: unknown table {unknown[0]!r} (a manifest has [defaults] and [[job]])")
        defaults = data.get("defaults", {})
        entries = [(f"{path}: job {i + 1}", j) for i, j in enumerate(data.get("job", []))]
        if not isinstance(defaults, dict) or not all(isinstance(j, dict) for _, j in entries):
            raise UserError(f"{path}: [defaults] is a table and each [[job]] one")
    else:
        entries = []
        for n, line in enumerate(text.splitlines(), 1):
            if not line.strip():
                continue
            try:
                entry = json.loads(line)
            except json.JSONDecodeError as exc:
                raise UserError(f"{path}:{n}: not JSON: {exc.msg}") from None
            if not isinstance(entry, dict):
                raise UserError(f"{path}:{n}: a job is a JSON object, got {show(entry)}")
            entries.append((f"{path}:{n}", entry))
    if not entries:
        raise UserError(f"{path}: no jobs")
    base = path.resolve().parent
    jobs = [_manifest_job(where, {**defaults, **entry}, flags, base) for where, entry in entries]
    return _unique(jobs, str(path))


def _manifest_job(where: str, entry: dict, flags: list[str], base: Path) -> Job:
    unknown = sorted(set(entry) - {*JOB_KEYS, "model", "output", "set"})
    if unknown:
        raise UserError(f"{where}: unknown key {unknown[0]!r} (a job has model, output, set and the render flags "
                        f"{', '.join(JOB_KEYS)})")
    model = entry.get("model")
    if model is not None and not isinstance(model, str):
        raise UserError(f"{where}: model: expected a path, got {show(model)}")
    if model is None and "scene" not in entry:
        raise UserError(f"{where}: a job names a model or a scene")
    if model is not None and not Path(model).is_absolute():
        model = str(base / model)            # (relative to the manifest)
    argv: list[str] = [model] if model else []
    argv += flags
    for key in JOB_KEYS:
        if key in entry:
            value = entry[key]
            if isinstance(value, bool) or not isinstance(value, str | int | float):
                raise UserError(f"{where}: {key}: expected a string or a number, got {show(value)}")
            argv += [f"--{key}", str(value)]
    sets = entry.get("set", {})
    if not isinstance(sets, dict):
        raise UserError(f"{where}: set: expected a table of scene keys, got {show(sets)}")
    for key, value in sets.items():
        argv += ["--set", f"{key}={json.dumps(value)}"]      # JSON's numbers, strings, arrays, booleans are TOML's
    animated = "turntable" in entry or "path" in entry
    stem = Path(model).stem if model else Path(str(entry["scene"])).stem
    output = entry.get("output", stem + (".webp" if animated else ".png"))
    if not isinstance(output, str) or Path(output).is_absolute() or ".." in Path(output).parts:
        raise UserError(f"{where}: output: expected a path inside the output folder, got {show(output)}")
    return Job(output, tuple(argv), output, model)


def _unique(jobs: list[Job], source: str) -> list[Job]:
    seen: dict[str, Job] = {}
    for j in jobs:
        if j.output in seen:
            raise UserError(f"{source}: two jobs write {j.output} (name each job's output)")
        seen[j.output] = j
    return jobs


def load_jobs(source: str, flags: list[str]) -> list[Job]:
    """JOBS as the command line gives it: a manifest file (.toml, .jsonl, .json) or a glob of models."""
    if Path(source).suffix.lower() in MANIFEST_SUFFIXES and not glob.has_magic(source):
        return manifest_jobs(Path(source), flags)
    return glob_jobs(source, flags)


# ---- keys: what decides a job's output -----------------------------------------------------------------
def input_files(job: Job) -> list[Path]:
    """The files whose content decides the job's output: the model and what it names (a .gltf's buffers and
    images, an OBJ's MTL and its maps), and any flag or --set value that names a file."""
    files: list[Path] = []
    if job.model:
        files += model_files(Path(job.model))
    for value in job.argv:
        text = value.split("=", 1)[1].strip("\"'") if value.count("=") and not value.startswith("-") else value
        p = Path(text)
        if len(text) < 4096 and p.suffix and p.is_file() and p not in files:
            files.append(p)
    return files


_MEMO: dict = {}             # (kind, path, mtime_ns, size) -> what it gave: each file read once per batch
MAX_MEMO = 4096


def _stamp(path: Path) -> tuple | None:
    try:
        st = path.stat()
    except OSError:
        return None
    return (str(path), st.st_mtime_ns, st.st_size)


def _memo(kind: str, path: Path, make):
    stamp = _stamp(path)
    if stamp is None:
        return make()
    key = (kind, *stamp)
    if key not in _MEMO:
        if len(_MEMO) >= MAX_MEMO:
            _MEMO.clear()
        _MEMO[key] = make()
    return _MEMO[key]


def model_files(path: Path) -> list[Path]:
    """The model and the files it names (a .gltf's buffers and images, an OBJ's MTL and its maps)."""
    return list(_memo("names", path, lambda: _model_files(path)))


def _model_files(path: Path) -> list[Path]:
    out = [path]
    suffix = path.suffix.lower()
    try:
        if suffix == ".gltf":
            doc = json.loads(path.read_text(encoding="utf-8"))
            for item in [*(doc.get("buffers") or []), *(doc.get("images") or [])]:
                uri = item.get("uri") if isinstance(item, dict) else None
                if isinstance(uri, str) and not uri.startswith("data:"):
                    out.append(path.parent / urllib.parse.unquote(uri))
        elif suffix == ".obj":
            from vkd20.model.materials import map_file

            raw = path.read_bytes()
            for lib in re.findall(rb"^[ \t]*mtllib[ \t]+([^\r\n#]+)", raw, re.M):
                mtl = path.parent / lib.decode("latin-1").strip()
                out.append(mtl)
                if mtl.is_file():
                    for line in mtl.read_text(encoding="latin-1").splitlines():
                        words = line.split("#", 1)[0].split()
                        if words and (words[0].lower().startswith("map_") or words[0].lower() in ("bump", "norm")):
                            out.append(mtl.parent / map_file(words[1:]).replace("\\", "/"))
    except (OSError, ValueError):
        pass                    # (the render reports the file's own error)
    return out


def job_key(job: Job) -> str:
    """sha256 of the job's flags, its input files' contents (a missing one as missing) and vkd20's version."""
    from vkd20 import __version__

    h = hashlib.sha256()
    h.update(json.dumps({"argv": job.argv, "output": job.output, "version": __version__}).encode())
    for f in input_files(job):
        h.update(str(f).encode())
        h.update(_memo("sha256", f, lambda f=f: _digest(f)))
    return h.hexdigest()


def _digest(path: Path) -> bytes:
    """sha256 of a file's content (memoised by its path, mtime and size: ten views of a model hash it once)."""
    try:
        with open(path, "rb") as fh:
            return hashlib.file_digest(fh, "sha256").digest()
    except OSError:
        return b"missing"
