# MuJoCo's Python bindings are compiled (pybind11) and ship no type stubs; this stub makes
# every attribute ``Any`` so pyright checks our code without false "unknown attribute" errors.
from typing import Any

__version__: str

def __getattr__(name: str) -> Any: ...
