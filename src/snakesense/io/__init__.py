"""Files: ANGLES.csv and SHAPE.csv (snakesense.io.csv), WT901 captures (snakesense.io.wt901capture),
CAN logs (snakesense.io.canlog), and outputs written whole or not at all (snakesense.io.atomic).
Formats: docs/formats.md. Imports only snakesense.model and the C extension."""
