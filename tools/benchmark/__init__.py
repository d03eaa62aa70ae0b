"""The speed table: `table` (the rows, measured), `sb3` and `vector` (the SB3 and vector-env
rows), `report` (the text table and the timings entries), `cli` (`scripts/benchmark.py`)."""
