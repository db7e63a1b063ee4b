"""Code shared by the safe algorithms and the evaluation: costs, edge sets, argument checks, logging, buffers."""
