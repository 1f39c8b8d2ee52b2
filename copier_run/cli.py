"""``copier-run``: compose the Hydra config, check it, run it. Nothing else happens here."""

from __future__ import annotations

import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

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
        fail(str(exc))


def fail(message: str) -> None:
    print(f"copier-run: error: {message}", file=sys.stderr)
    sys.exit(2)


def composition_error(overrides: list[str]) -> str | None:
    """Compose the config as Hydra will; a composition error as one line (None if it composes).

    Hydra reports these itself, over several lines; for a single run we say it in one line first.
    """
    from hydra import compose, initialize_config_dir
    from hydra.errors import MissingConfigException

    try:
        with initialize_config_dir(CONFIGS, version_base="1.3"):
            OmegaConf.to_container(compose("config", overrides=overrides), resolve=True)
    except MissingConfigException as exc:
        group, _, option = (exc.missing_cfg_file or "").partition("/")
        choices = ", ".join(o for o in (exc.options or []) if not o.endswith("_schema"))
        return f"{group}={option}: no such option in configs/{group}/ (choose one of {choices})"
    except Exception as exc:  # Hydra and OmegaConf errors: the first line of each says what and where
        first = str(exc).strip().splitlines()[0]
        cause = exc.__cause__ or exc.__context__
        why = str(cause).strip().splitlines()[0] if cause and str(cause).strip() else ""
        return f"{first.rstrip('.')}: {why}" if why and why != first else first
    return None


def entry() -> None:
    """Console script. Single runs are composed once up front so a bad override is one line."""
    args = sys.argv[1:]
    if not any(a.startswith("-") for a in args):  # not a multirun, --cfg, --help, ...
        problem = composition_error(args)
        if problem:
            fail(problem)
    main()


if __name__ == "__main__":
    entry()
