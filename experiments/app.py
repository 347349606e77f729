"""What every Hydra entry point shares: the one-line user errors and the compose API.

    @hydra.main(config_path=str(CONFIG_DIR), config_name="train", version_base="1.3")
    @one_line_errors
    def cli(cfg): ...

    if __name__ == "__main__":
        launch(cli)        # malformed YAML refused in one line, then Hydra's own main

`compose(name, argv)` gives the same composed config without a Hydra job (tests, notebooks);
`domain=module:ATTR` works in both;
keys that default to `${hydra:runtime.output_dir}` must then be given.
"""

from __future__ import annotations

import functools
import os
import sys

import hydra

from blindjax.errors import ConfigError
from experiments.config import CONFIG_DIR, ConfigFileError, check_config_yaml, domain_arguments


def one_line_errors(task):
    """A refused setting (ConfigError) prints `error: ...` and exits 1, no traceback, unless
    HYDRA_FULL_ERROR=1."""
    @functools.wraps(task)
    def wrapped(cfg):
        try:
            return task(cfg)
        except ConfigError as err:
            if os.environ.get("HYDRA_FULL_ERROR") == "1":
                raise
            print(f"error: {err}", file=sys.stderr, flush=True)
            sys.exit(1)
    return wrapped


def launch(cli) -> None:
    """Hydra's main after what must happen before it composes: malformed YAML refused in one
    line, `domain=module:ATTR` (a domain defined outside blindjax) loaded."""
    try:
        check_config_yaml(sys.argv[1:])
        sys.argv[1:] = domain_arguments(sys.argv[1:])
    except (ConfigFileError, ConfigError) as err:
        sys.exit(f"error: {err}")
    cli()


def compose(config_name: str, argv: list[str]):
    """The config `config_name` composed with `argv`'s overrides, outside a Hydra job."""
    argv = domain_arguments(list(argv))
    with hydra.initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return hydra.compose(config_name, overrides=argv)
