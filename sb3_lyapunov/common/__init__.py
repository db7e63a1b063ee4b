"""Code shared by the safe algorithms: cost extraction, edge sets, cost-aware logging and buffers."""
