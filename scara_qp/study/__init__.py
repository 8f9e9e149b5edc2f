"""The study layer: sweeps and their harness, population statistics, tables, figures, reports
and the qpbenchmark bridge. Imports every layer below it; its modules load pandas and
matplotlib, so nothing is imported here: `scara_qp` re-exports the public names lazily."""
