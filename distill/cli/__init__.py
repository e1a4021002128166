"""The command line (top layer): one module per command or command group, each with ``register(app)``.

Every command parses its options, calls one library function and prints; nothing in the library imports this
package.
"""

from distill.cli.app import app, main

__all__ = ["app", "main"]
