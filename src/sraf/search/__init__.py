"""The search: the compiled kernel, ``plan`` and its result, and the ranking of candidates."""
