"""An example scara-qp plugin: the backend `cold-daqp` and the scenario family `jitter-N:seed=S`."""
