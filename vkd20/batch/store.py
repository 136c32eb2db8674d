"""Where a batch's outputs go: a local folder, or any fsspec URL (`s3://bucket/thumbs`, `gcs://...`,
`file:///...`; fsspec comes with the dask extra). For a URL each job renders into a local temporary folder
and its files are then uploaded, each to a hidden name and moved into place, the sidecar last: the key a
re-run looks for is only there once the image is."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from vkd20.errors import UserError


def is_url(target: str | Path) -> bool:
    return "://" in str(target)


class Store:
    def __init__(self, target: str | Path):
        self.target = str(target)
        self.url = is_url(target)
        if self.url:
            try:
                import fsspec
            except ImportError:
                raise UserError(f"{self.target}: an output URL needs fsspec: pip install 'vkd20[dask]'") from None
            try:
                self.fs, self.root = fsspec.core.url_to_fs(self.target)
            except (ValueError, ImportError) as exc:
                raise UserError(f"{self.target}: {exc}") from None
        else:
            self.fs, self.root = None, str(Path(target))

    def __repr__(self) -> str:
        return self.target

    def prepare(self) -> None:
        if self.url:
            self.fs.makedirs(self.root, exist_ok=True)
        else:
            Path(self.root).mkdir(parents=True, exist_ok=True)

    def read_text(self, name: str) -> str | None:
        try:
            if self.url:
                return self.fs.cat_file(f"{self.root}/{name}").decode()
            return (Path(self.root) / name).read_text()
        except (OSError, UnicodeDecodeError, FileNotFoundError):
            return None

    def exists(self, name: str) -> bool:
        return self.fs.exists(f"{self.root}/{name}") if self.url else (Path(self.root) / name).exists()

    @contextlib.contextmanager
    def staging(self) -> Iterator[Path]:
        """The folder to write into: the output folder itself, or for a URL a temporary one (removed after)."""
        if not self.url:
            yield Path(self.root)
            return
        folder = Path(tempfile.mkdtemp(prefix="vkd20-batch-"))
        try:
            yield folder
        finally:
            shutil.rmtree(folder, ignore_errors=True)

    def commit(self, staging: Path, names: list[str]) -> None:
        """Upload the staged files (a URL's): each to a hidden name, then moved into place, in the given order."""
        if not self.url:
            return
        for name in names:
            local = staging / name
            final = f"{self.root}/{name}"
            hidden = f"{self.root}/{Path(name).parent.as_posix()}/.{Path(name).name}.tmp{os.getpid()}".replace(
                "/./", "/")
            self.fs.makedirs(f"{self.root}/{Path(name).parent.as_posix()}", exist_ok=True)
            self.fs.put(str(local), hidden, recursive=local.is_dir())
            self.fs.mv(hidden, final, recursive=local.is_dir())
