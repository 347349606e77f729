hydra:
  run:
    dir: results/tables/predictor_cpu/shelf-chs-cnn
  sweep:
    dir: multirun/table1/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
  launcher:
    _target_: hydra._internal.core_plugins.basic_launcher.BasicLauncher
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params:
      domain: pipes,shelf
      planner: chs,cmax,wunknown
      predictor: none
  help:
    app_name: ${hydra.job.name}
    header: '${hydra.help.app_name} is powered by Hydra.

      '
    footer: 'Powered by Hydra (https://hydra.cc)

      Use --hydra-help to view Hydra specific help

      '
    template: '${hydra.help.header}

      == Configuration groups ==

      Compose your configuration from those groups (group=option)


      $APP_CONFIG_GROUPS


      == Config ==

      Override anything in the config (foo.bar=value)


      $CONFIG


      ${hydra.help.footer}

      '
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][HYDRA] %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
    root:
      level: INFO
      handlers:
      - console
    loggers:
      logging_example:
        level: DEBUG
    disable_existing_loggers: false
  job_logging:
    version: 1
    root:
      level: ERROR
    disable_existing_loggers: true
    loggers:
      absl:
        level: WARNING
      jax._src.xla_bridge:
        level: WARNING
      matplotlib:
        level: WARNING
  env: {}
  mode: RUN
  searchpath: []
  callbacks:
    table:
      _target_: experiments.callbacks.PrintTable
  output_subdir: .hydra
  overrides:
    hydra:
    - hydra.mode=RUN
    - hydra.run.dir=results/tables/predictor_cpu/shelf-chs-cnn
    - hydra/job_logging=disabled
    task:
    - experiment=table1
    - domain=shelf
    - planner=chs
    - predictor=cnn
    - n_scenes=24
    - batch_size=8
    - loop.pop_batch=64
    - loop.capacity=524288
    - loop.plan_timeout_s=900
    - loop.plan_max_expansions=40000
  job:
    name: run
    chdir: false
    override_dirname: batch_size=8,domain=shelf,loop.capacity=524288,loop.plan_max_expansions=40000,loop.plan_timeout_s=900,loop.pop_batch=64,n_scenes=24,planner=chs,predictor=cnn
    id: ???
    num: ???
    config_name: config
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys:
        - experiment
        - output_dir
        - devices
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: /work/main
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: /work/main/conf
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: /work/main/results/tables/predictor_cpu/shelf-chs-cnn
    choices:
      experiment: table1
      scene: null
      contact: oracle
      backend: geometric
      predictor: cnn
      planner: chs
      domain: shelf
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: disabled
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: basic
      hydra/output: default
  verbose: false
