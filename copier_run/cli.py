"""``copier-run``: compose the Hydra config, check it, run it. Nothing else happens here."""

from __future__ import annotations

import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

from copier_run.config import register
from copier_run.errors import ConfigError

register()
#: the configs/ folder at the repository root (installed editable by `make install`)
CONFIGS = str(Path(__file__).resolve().parent.parent / "configs")


@hydra.main(version_base="1.3", config_path=CONFIGS, config_name="config")
def main(cfg: DictConfig) -> str:
    # Imported here so that `copier-run --help` and config errors do not pay for torch and SB3.
    from copier_run.plan import make_plan
    from copier_run.runner import run

    try:
        return run(make_plan(cfg))
    except ConfigError as exc:
        print(f"copier-run: error: {exc}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
