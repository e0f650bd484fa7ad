"""Server settings: one frozen dataclass, read once through a cached get_settings()."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")


@dataclass(frozen=True)
class Settings:
    host: str = "127.0.0.1"  # bind address: loopback unless told otherwise
    port: int = 8000
    data_dir: Path = field(default_factory=lambda: Path("jaql-data"))  # sessions live here
    token: str | None = None  # required on every request when set (other hosts than loopback)
    max_body_bytes: int = 1_000_000  # REST bodies
    max_upload_bytes: int = 200_000_000  # imported session zips
    save_every: float = 60.0  # [s] learner state saved this often while a session runs
    viewer: bool = True  # start the viser 3-D view
    plot_worker: bool = True  # value maps in a worker process (off: in the server, slower)

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ValueError(f"port must be 0 to 65535, got {self.port}")
        if self.host not in LOCAL_HOSTS and not self.token:
            raise ValueError(
                f"binding to {self.host!r} exposes the studio: give an access token "
                "(jaql serve --token T), or bind 127.0.0.1"
            )
        if self.save_every <= 0:
            raise ValueError(f"save_every must be > 0 s, got {self.save_every}")


@lru_cache
def get_settings() -> Settings:
    """Settings from the environment (JAQL_DATA_DIR, JAQL_TOKEN); tests override this."""
    return Settings(
        data_dir=Path(os.environ.get("JAQL_DATA_DIR", "jaql-data")),
        token=os.environ.get("JAQL_TOKEN") or None,
    )
