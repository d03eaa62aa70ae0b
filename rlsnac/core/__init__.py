"""Layer 1, the base: errors, config checks, the robot's spec, atomic files, seeds, state files
and the committed limits file. Imports nothing else of the package."""
