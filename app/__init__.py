"""cocarry: human-robot co-carrying with the Adaptive Collaborative Interface (the browser app and
its layers).
"""

from .core.memory import prefer_system_arrow_pool

prefer_system_arrow_pool()  # before rerun loads pyarrow: see core.memory
