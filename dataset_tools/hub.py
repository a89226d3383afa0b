"""Push a dataset to, and pull one from, a Hugging Face Hub dataset repo, or a local folder acting as one.

The remote is injectable (`Remote`): `HubRemote` talks to the Hub through huggingface-hub (endpoint, token
and even the `HfApi` / `snapshot_download` callables can be swapped, which the tests do to stay offline);
`FolderRemote` keeps repos as folders `<base>/<owner>/<name>` (a shared drive, or the tests).
"""

from __future__ import annotations

import contextlib
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from dataset_tools.errors import raise_if
from dataset_tools.validate import validate
from dataset_tools.writer import atomic_dir, check_target

CODEBASE_VERSION = "v3.0"  # LeRobot tags pushed datasets with it; LeRobotDataset(repo_id) asks for it


class Remote(Protocol):
    def upload(self, root: Path, repo_id: str) -> str: ...

    def download(self, repo_id: str, dest: Path, revision: str | None = None) -> None: ...


class HubRemote:
    def __init__(
        self,
        endpoint: str | None = None,
        token: str | None = None,
        private: bool | None = None,
        api_factory: Callable[..., Any] | None = None,
        snapshot_download: Callable[..., Any] | None = None,
    ) -> None:
        self.endpoint, self.token, self.private = endpoint, token, private
        if api_factory is None:
            from huggingface_hub import HfApi

            api_factory = HfApi
        if snapshot_download is None:
            from huggingface_hub import snapshot_download as _sd

            snapshot_download = _sd
        self._api_factory, self._snapshot_download = api_factory, snapshot_download

    def upload(self, root: Path, repo_id: str) -> str:
        api = self._api_factory(endpoint=self.endpoint, token=self.token)
        api.create_repo(repo_id=repo_id, repo_type="dataset", private=self.private, exist_ok=True)
        api.upload_folder(
            repo_id=repo_id, folder_path=str(root), repo_type="dataset", ignore_patterns=["images/"]
        )
        with contextlib.suppress(Exception):  # no tag yet
            api.delete_tag(repo_id, tag=CODEBASE_VERSION, repo_type="dataset")
        api.create_tag(repo_id, tag=CODEBASE_VERSION, repo_type="dataset")
        return f"{self.endpoint or 'https://huggingface.co'}/datasets/{repo_id}"

    def download(self, repo_id: str, dest: Path, revision: str | None = None) -> None:
        self._snapshot_download(
            repo_id,
            repo_type="dataset",
            revision=revision,
            local_dir=str(dest),
            endpoint=self.endpoint,
            token=self.token,
        )


class FolderRemote:
    def __init__(self, base: str | Path) -> None:
        self.base = Path(base)

    def _repo(self, repo_id: str) -> Path:
        if repo_id.count("/") != 1 or ".." in repo_id:
            raise ValueError(f"repo id {repo_id!r}, expected 'owner/name'")
        return self.base / repo_id

    def upload(self, root: Path, repo_id: str) -> str:
        target = self._repo(repo_id)
        with atomic_dir(target, overwrite=True) as tmp:
            shutil.copytree(root, tmp, ignore=shutil.ignore_patterns("images"))
        return str(target)

    def download(self, repo_id: str, dest: Path, revision: str | None = None) -> None:
        src = self._repo(repo_id)
        if not src.is_dir():
            raise FileNotFoundError(f"no repo {repo_id!r} in {self.base}")
        shutil.copytree(src, dest)


def push(root: str | Path, repo_id: str, remote: Remote) -> str:
    """Validate, then upload. Returns where it went."""
    rep = validate(root)
    raise_if(rep.problems, f"not pushing {root}: it does not validate")
    return remote.upload(Path(root), repo_id)


def pull(
    repo_id: str, root: str | Path, remote: Remote, revision: str | None = None, overwrite: bool = False
) -> Path:
    """Download into a temporary folder beside `root`, validate, then move into place."""
    root = Path(root)
    check_target(root.absolute(), overwrite)
    with atomic_dir(root, overwrite) as tmp:
        remote.download(repo_id, tmp, revision)
        for cache in (tmp / ".cache",):  # snapshot_download(local_dir=...) bookkeeping
            shutil.rmtree(cache, ignore_errors=True)
        rep = validate(tmp)
        raise_if(rep.problems, f"pulled {repo_id} does not validate")
    return root
