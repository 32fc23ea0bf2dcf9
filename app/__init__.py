"""cocarry: human-robot co-carrying with the Adaptive Collaborative Interface (the browser app and
its layers).
"""
