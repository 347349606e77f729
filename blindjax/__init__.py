"""blindjax: contact-driven manipulation in the blind, batched in JAX (Saleem, Yuan, Likhachev)."""

__version__ = "0.1.0"
