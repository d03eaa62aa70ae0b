"""The docs' generated tables and numbers: `numbers` (the markers, the pages, the data),
`blocks` (the tables), `cli` (`scripts/docs.py`)."""
