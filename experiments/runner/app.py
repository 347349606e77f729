"""What every Hydra entry point shares: the one-line user errors and the compose API.

    @hydra.main(config_path=str(CONFIG_DIR), config_name="train", version_base="1.3")
    @one_line_errors
    def cli(cfg): ...

    if __name__ == "__main__":
        launch(cli, "experiments.train")   # old flags and malformed YAML refused in one line

`compose(name, argv)` gives the same composed config without a Hydra job (tests, notebooks);
`domain=module:ATTR` works in both;
keys that default to `${hydra:runtime.output_dir}` must then be given (`value(cfg, key)` says so).
"""

from __future__ import annotations

import functools
import os
import sys

import hydra
from omegaconf import DictConfig
from omegaconf.errors import InterpolationResolutionError

from blindjax.errors import ConfigError
from experiments.runner.config import (
    CONFIG_DIR,
    ConfigFileError,
    SettingError,
    check_config_yaml,
    domain_arguments,
)

HYDRA_FLAGS = {"--cfg", "-c", "--help", "-h", "--hydra-help", "--version", "--package", "-p",
               "--run", "-r", "--multirun", "-m", "--config-path", "-cp", "--config-name", "-cn",
               "--config-dir", "-cd", "--info", "-i", "--shell-completion", "-sc", "--resolve",
               "--experimental-rerun"}


def value(cfg: DictConfig, key: str):
    """cfg[key], or a ConfigError saying to give it where it defaults to the Hydra run
    directory and no Hydra job is running (the compose API)."""
    try:
        return cfg[key]
    except InterpolationResolutionError as e:
        raise SettingError(key, "${hydra:runtime.output_dir}", "given outside a Hydra job",
                           message=f"config key {key} defaults to the Hydra run directory: "
                           f"give {key}=PATH when composing outside a Hydra job") from e


def old_flags(argv: list[str], app: str, renamed: dict[str, str]) -> None:
    """Refuse the argparse spellings an entry point had before it was a Hydra app, giving the
    new one: `--scenes 100` -> scenes=100. `renamed` maps the flags whose key changed to a
    template, "{}" standing for the flag's argument (`--set`: "domain.{}", `--no-plan`:
    "plan=false")."""
    args = iter(argv)
    for arg in args:
        flag, sep, given = arg.partition("=")
        if not flag.startswith("--") or flag in HYDRA_FLAGS:
            continue
        new = renamed.get(flag, flag[2:].replace("-", "_") + "={}")
        if "{}" in new:
            new = new.replace("{}", given if sep else next(args, "VALUE"))
        raise SystemExit(f"error: {flag} is the old spelling: {app} is a Hydra app now; write "
                         f"{new} (python -m {app} --help lists the keys)")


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


def launch(cli, app: str | None = None, renamed: dict[str, str] | None = None) -> None:
    """Hydra's main after what must happen before it composes: an old argparse flag refused
    with its new spelling (`app` the module, `renamed` as in `old_flags`), malformed YAML
    refused in one line, `domain=module:ATTR` (a domain defined outside blindjax) loaded."""
    if app is not None:
        old_flags(sys.argv[1:], app, renamed or {})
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
