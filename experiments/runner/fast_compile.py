"""Imported first by the entry points that plan: XLA's fast-compile default on a GPU.

blindjax computes module constants at import, which starts JAX's backend, so the flag must be in
`XLA_FLAGS` before any blindjax import: entry points import this module first (then an
`# isort: split`). What the flag does and how to turn it off: `experiments.runner.compiling`.
"""

from experiments.runner.compiling import fast_gpu_compile

ADDED = fast_gpu_compile()
